"""The run schema is the one source of the settings: the flags, TOML keys, RunConfig's
fields, make_toolbox's keywords and the reference are made from it; the task profiles
are the one source of each task's values."""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
from pathlib import Path

import gymnasium as gym
import pytest

import basil_gp as bg
from basil_gp.app.cli import build_parser
from basil_gp.app.config import RunConfig, load_toml
from basil_gp.base import settings, tasks
from basil_gp.base.errors import ConfigError
from basil_gp.base.settings import RUN_SETTINGS, SETTINGS, TOML_KEYS, TOOLBOX_SETTINGS
from basil_gp.engine.numpy_kernels import KERNELS
from basil_gp.search.toolbox import BASE_DEFAULTS, task_defaults

ROOT = Path(__file__).resolve().parents[1]
# The flags of basil evolve that are not run settings: how the command runs, not the run
NOT_SETTINGS = {
    "-h", "--help", "--config", "--out", "--resume", "--quiet", "--dask-timeout", "--dask-logs"
}
needs_box2d = pytest.mark.skipif(
    importlib.util.find_spec("Box2D") is None, reason='needs pip install "basil-gp[box2d]"'
)


def evolve_parser() -> argparse.ArgumentParser:
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices["evolve"]


def test_settings_are_of_a_known_kind_and_scope():
    for s in SETTINGS.values():
        assert s.kind in settings.KINDS and s.scope in settings.SCOPES, s.name
        assert (s.kind == "choice") == bool(s.choices), s.name
        assert s.in_run or not (s.flag or s.key), s.name


def test_every_evolve_flag_comes_from_the_schema():
    actions = evolve_parser()._actions
    flags = {flag: action for action in actions for flag in action.option_strings}
    schema_flags = {s.flag: s for s in RUN_SETTINGS.values() if s.flag.startswith("--")}
    assert set(flags) - NOT_SETTINGS == set(schema_flags)
    for flag, setting in schema_flags.items():
        assert flags[flag].dest == setting.name
        assert flags[flag].default is None  # a flag not given leaves the TOML file's value
        assert flags[flag].help.replace("%%", "%") == settings.help_text(setting)
        if setting.kind == "choice":
            assert tuple(flags[flag].choices) == setting.choices
    (positional,) = [a for a in actions if not a.option_strings]
    assert positional.dest == "env" and positional.metavar == SETTINGS["env"].flag


def test_every_toml_key_comes_from_the_schema(tmp_path):
    values = {"env": '"CartPole-v1"', "env_kwargs": "{ a = 1 }", "variables": '["a"]',
              "actions": '["b"]', "init": '["p.basil"]', "descriptor": '"behaviour"',
              "dask": '"tcp://host:8786"'}
    path = tmp_path / "run.toml"
    path.write_text("".join(f"{key} = {values.get(s.name, 1)}\n" for key, s in TOML_KEYS.items()))
    assert list(load_toml(path)) == list(RUN_SETTINGS)
    path.write_text("popsize = 3\n")
    with pytest.raises(ConfigError) as info:
        load_toml(path)
    assert f"allowed keys: {', '.join(sorted(TOML_KEYS))}" in str(info.value)
    assert TOML_KEYS["lambda"].name == "lam"


def test_runconfig_fields_are_the_run_settings_with_their_defaults():
    fields = dataclasses.fields(RunConfig)
    assert [f.name for f in fields] == list(RUN_SETTINGS)
    config = RunConfig()
    for name in RUN_SETTINGS:
        assert getattr(config, name) == settings.run_default(name), name
    assert RunConfig().init is not RunConfig().init  # a new list for each


def test_make_toolbox_keywords_are_the_toolbox_settings():
    assert list(BASE_DEFAULTS) == list(TOOLBOX_SETTINGS)
    assert set(RunConfig().toolbox_settings()) == {
        s.keyword for s in RUN_SETTINGS.values() if s.in_toolbox
    }
    assert set(bg.make_toolbox("CartPole-v1").config) == set(BASE_DEFAULTS) | {"seed"}
    with pytest.raises(ConfigError, match="unknown setting.*allowed: " + ", ".join(
            sorted(BASE_DEFAULTS))):
        bg.make_toolbox("CartPole-v1", popsize=3)


def test_the_reference_lists_every_setting_and_task():
    text = settings.reference_markdown()
    for s in SETTINGS.values():
        row = f"| `{s.flag}` | `{s.key}` |" if s.in_run else f"| `{s.keyword}` |"
        assert row in text, s.name
    for task in tasks.PROFILES:
        assert f"| `{task}` |" in text
    page = (ROOT / "docs" / "reference.md").read_text()
    start, end = "<!-- settings-reference -->\n", "<!-- /settings-reference -->"
    written = page.split(start)[1].split(end)[0]
    assert written == text.rstrip("\n") + "\n", (
        "docs/reference.md is not the schema's reference: run python docs/hooks.py"
    )


def test_help_shows_a_tasks_real_default(capsys):
    with pytest.raises(SystemExit):
        build_parser().parse_args(["evolve", "--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert ("--episodes N search episodes per policy and generation (default 5; "
            "MountainCar-v0 10, LunarLander-v3 20)") in out
    assert task_defaults("MountainCar-v0")["episodes"] == 10
    assert task_defaults("CartPole-v1")["episodes"] == 5


@pytest.mark.parametrize("task", ["CartPole-v1", "MountainCar-v0", "Acrobot-v1"])
def test_each_task_value_the_help_names_is_the_one_a_run_gets(task):
    config = RunConfig(env=task).with_defaults()
    toolbox = task_defaults(task)
    for name, value in tasks.PROFILES[task].defaults.items():
        setting = SETTINGS[name]
        got = toolbox[setting.keyword] if setting.in_toolbox else getattr(config, name)
        assert got == value, name
        if value != setting.default:
            assert f"{task} {settings.format_value(value)}" in settings.help_text(setting)


@needs_box2d
def test_a_task_on_gymnasiums_envs_gets_the_values_the_help_names():
    config = RunConfig(env="LunarLander-v3").with_defaults()
    documented = tasks.PROFILES["LunarLander-v3"].defaults  # its own (the test above)
    for name, value in tasks.GYMNASIUM_DEFAULTS.items():
        setting = SETTINGS[name]
        got = task_defaults("LunarLander-v3")[name] if setting.in_toolbox else getattr(
            config, name)
        assert got == documented.get(name, value), name
        assert f"on Gymnasium's envs {settings.format_value(value)}" in settings.help_text(
            setting)
    assert config.episodes is None and task_defaults("LunarLander-v3")["episodes"] == 20


def test_what_a_task_sets_is_a_setting_it_may_set():
    derived = tasks.derived_defaults(bg.get_task("CartPole-v1"), native=False)
    for name in [*derived, *(k for p in tasks.PROFILES.values() for k in p.defaults)]:
        assert settings.find(name).per_task, name
    for profile in tasks.PROFILES.values():
        for name, value in profile.defaults.items():
            settings.validate(name, value)
    for name in derived:  # a rule, not one number: the help says it in words
        assert settings.gymnasium_words(SETTINGS[name]) or SETTINGS[name].default_text, name


@pytest.mark.parametrize("task", sorted(tasks.PROFILES))
def test_profiles_agree_with_gymnasium_and_the_engine(task):
    profile = tasks.PROFILES[task]
    assert profile.id == task
    assert profile.reward_threshold == gym.spec(task).reward_threshold
    assert profile.kernel is None or profile.kernel in KERNELS
    if profile.obs_names is not None:
        assert len(profile.ranges) == len(profile.obs_names)
        assert all(0 <= d < len(profile.obs_names) for d in profile.behaviour_dims)


def test_a_users_task_gets_a_derived_profile():
    spec = bg.get_task("CartPole-v1", env_kwargs={"sutton_barto_reward": True},
                       obs_names=["x", "v", "a", "w"])
    profile = tasks.task_profile(spec, native=False)
    assert profile.kernel is None and profile.obs_names == ("x", "v", "a", "w")
    assert profile.defaults["max_rules"] == 2  # the documented task's, above the derived
    assert profile.defaults["iterate_every"] == 1
    assert bg.make_toolbox(spec).profile.behaviour_dims == (2, 0)


@pytest.mark.parametrize(
    "name, value, words",
    [
        ("lambda", -1, "lambda must be a finite number >= 0, got -1"),
        ("lam", float("nan"), "lam must be a finite number >= 0, got nan"),
        ("episodes", 1.5, "episodes must be an integer >= 1, got 1.5"),
        ("n_rules", 0, "n_rules must be an integer >= 1, got 0"),
        ("backend", "gpu", "backend must be one of 'auto', 'numba', 'numpy', 'gymnasium'"),
        ("target", float("-inf"), "target must be a number (inf: never stop on it), got -inf"),
        ("init", "p.basil", "init must be a list of policy files, got 'p.basil'"),
        ("seed", None, "seed must be an integer >= 0, got None"),
    ],
)
def test_validate_names_the_key_the_value_and_what_is_allowed(name, value, words):
    with pytest.raises(ConfigError) as info:
        settings.validate(name, value)
    assert words in str(info.value)


def test_validate_lets_through_what_is_allowed():
    assert settings.validate("target", float("inf")) == float("inf")
    assert settings.validate("episodes", None) is None  # the task's
    assert settings.validate("descriptor", "behaviour") == "behaviour"
    with pytest.raises(ConfigError, match="n_rules must be an integer >= 1, got 0"):
        bg.make_toolbox("CartPole-v1", n_rules=0)
