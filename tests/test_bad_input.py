"""Bad input of every kind: exit status 2, one message, no traceback, nothing lost."""

from __future__ import annotations

import json
import os
import pickle
import random
import stat
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, seed, settings
from hypothesis import strategies as st

import basil_gp as bg
from basil_gp.app.cli import main
from basil_gp.app.config import RunConfig
from basil_gp.app.run import evolve
from basil_gp.base.errors import BasilError, PolicySyntaxError, PolicyTaskError
from basil_gp.language import syntax

POLICY = "if s[2] > -0.02 and s[3] > -0.30 then 1 else 0\n"
TINY = ["--population", "8", "--generations", "2", "--episodes", "2", "--test-episodes", "5",
        "--validation-episodes", "5", "--target", "1e9", "--quiet"]
HUGE = "9" * 5000


def run(capsys, *argv) -> tuple[int, str, str]:
    """``basil ARGV`` in process: status, stdout and stderr."""
    status = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return status, out, err


def assert_one_message(status: int, err: str, words: str = "") -> None:
    assert status == 2, err
    assert "Traceback" not in err
    assert err.startswith("basil ") and ": error: " in err, err
    assert words in err, err
    assert err.count("\n") <= 6, err


@pytest.fixture
def files(tmp_path):
    (tmp_path / "p.basil").write_text(POLICY)
    (tmp_path / "a_file").write_text("mine\n")
    (tmp_path / "a_dir").mkdir()
    (tmp_path / "huge_index.basil").write_text(f"if s[{HUGE}] > 0 then 1 else 0\n")
    (tmp_path / "huge_action.basil").write_text(f"if s[1] > 0 then {HUGE} else 0\n")
    return tmp_path


# -- policy text ------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["huge_index", "huge_action"])
@pytest.mark.parametrize("command", ["eval", "explain", "simplify", "export"])
def test_a_5000_digit_index_is_a_syntax_error(capsys, files, name, command):
    argv = [command, files / f"{name}.basil", "--env", "CartPole-v1"]
    status, _, err = run(capsys, *argv)
    assert_one_message(status, err, "has 5,000 digits")
    assert "line 1, column" in err and "at most 9 digits" in err
    assert max(len(line) for line in err.splitlines()) < 120  # the line is cut around it


def test_verify_reports_a_huge_index(capsys, files):
    status, out, err = run(capsys, "verify", files / "huge_index.basil")
    assert status == 1 and "has 5,000 digits" in out and "Traceback" not in err


# -- seeds, episodes, numbers -----------------------------------------------------------


@pytest.mark.parametrize(
    "argv",
    [
        ["eval", "{p}", "--env", "CartPole-v1", "--seed", "-1"],
        ["explain", "{p}", "--env", "CartPole-v1", "--seed", "-1"],
        ["render", "{p}", "--env", "CartPole-v1", "--seed", "-1", "--out", "{tmp}/x.gif"],
        ["simplify", "{p}", "--env", "CartPole-v1", "--prune-unused", "--seed", "-1"],
    ],
)
def test_negative_reset_seeds(capsys, files, argv):
    argv = [a.format(p=files / "p.basil", tmp=files) for a in argv]
    assert_one_message(*run(capsys, *argv)[::2], "--seed must be at least 0")


@pytest.mark.parametrize(
    "flags, words",
    [
        (["--seed", "-1"], "seed must be an integer >= 0"),
        (["--episodes", "500001"], "at most 500,000"),
        (["--validation-episodes", "500001"], "at most 500,000"),
        (["--lambda", "nan"], "lambda must be a finite number"),
        (["--lambda", "inf"], "lambda must be a finite number"),
        (["--target", "nan"], "target must be a number"),
        (["--init", "{tmp}/bad.basil"], "line 1, column"),
        (["--dask", "not a url"], "is not a Dask scheduler address"),
        (["--dask-timeout", "0", "--workers", "2"], "--dask-timeout must be"),
    ],
)
def test_evolve_refuses_and_claims_nothing(capsys, files, flags, words):
    (files / "bad.basil").write_text("if s[0] >> 1 then 1 else 0\n")
    out = files / "run"
    argv = ["evolve", "CartPole-v1", *TINY, "--out", out, *[f.format(tmp=files) for f in flags]]
    assert_one_message(*run(capsys, *argv)[::2], words)
    assert not out.exists()  # nothing claimed: the same command, fixed, runs


@pytest.mark.parametrize(
    "toml, words",
    [
        ("init = 5", "init must be a list of policy files"),
        ("init = [1]", "init must be a list of policy files"),
        ('target = "x"', "target must be a number"),
        ('seed = "x"', "seed must be an integer"),
        ("seed = 1.5", "seed must be an integer"),
        ('env = "Pendulum-v1"', "differs from the config file's env"),
        ("env = 3", "env must be a task id"),
        ('dask = 5', "dask must be a scheduler address"),
    ],
)
def test_toml_values_of_the_wrong_kind(capsys, files, toml, words):
    (files / "run.toml").write_text(toml + "\n")
    flags = TINY[: TINY.index("--target")] + ["--quiet"]  # the file's target, not a flag
    argv = ["evolve", "CartPole-v1", *flags, "--config", files / "run.toml", "--out", files / "r"]
    assert_one_message(*run(capsys, *argv)[::2], words)


def test_toml_env_alone_names_the_task(capsys, files):
    (files / "run.toml").write_text('env = "Pendulum-v1"\n')
    argv = ["evolve", *TINY, "--config", files / "run.toml", "--out", files / "r"]
    assert_one_message(*run(capsys, *argv)[::2], "Discrete action space")


# -- output paths -----------------------------------------------------------------------


@pytest.mark.parametrize(
    "out, words",
    [
        ("/proc/x", "cannot create the run directory"),
        ("{tmp}/a_file/run", "cannot create the run directory"),
        ("{tmp}/a_file", "is not a directory"),
    ],
)
def test_evolve_out_that_cannot_be_a_directory(capsys, files, out, words):
    argv = ["evolve", "CartPole-v1", *TINY, "--out", out.format(tmp=files)]
    assert_one_message(*run(capsys, *argv)[::2], words)
    assert (files / "a_file").read_text() == "mine\n"


@pytest.mark.parametrize(
    "out, words",
    [
        ("{tmp}/a_dir", "is a directory"),
        ("/proc/x.gif", "cannot write"),
        ("{tmp}/a_file/x.gif", "is not a directory"),
    ],
)
def test_render_out_that_cannot_take_a_gif(capsys, files, out, words):
    argv = ["render", files / "p.basil", "--env", "CartPole-v1", "--steps", "2",
            "--out", out.format(tmp=files)]
    assert_one_message(*run(capsys, *argv)[::2], words)


# -- run directories --------------------------------------------------------------------


def test_a_directory_of_the_users_files_is_never_overwritten(capsys, files):
    mine = files / "mine"
    mine.mkdir()
    (mine / "report.md").write_text("my report\n")
    (mine / "best.basil").write_text(POLICY)
    status, _, err = run(capsys, "evolve", "CartPole-v1", *TINY, "--out", mine)
    assert_one_message(status, err, "not a basil run (best.basil, report.md)")
    assert sorted(p.name for p in mine.iterdir()) == ["best.basil", "report.md"]
    assert (mine / "report.md").read_text() == "my report\n"


def test_ctrl_c_in_the_first_generation_resumes_from_generation_0(files):
    config = RunConfig(env="CartPole-v1", population=8, generations=3, episodes=2,
                       validation_episodes=5, test_episodes=5, target=1e9)

    def interrupted(func, jobs):
        raise KeyboardInterrupt

    out = files / "cut"
    with pytest.raises(KeyboardInterrupt):
        evolve(config, out, map=interrupted)
    assert sorted(p.name for p in out.iterdir()) == ["config.json"]
    resumed = evolve(RunConfig(env=""), out, resume=True)
    full = evolve(config, files / "full")
    assert resumed.archive == full.archive and bg.unparse(resumed.best) == bg.unparse(full.best)


def run_dir(capsys, files, name="run", *more) -> Path:
    out = files / name
    status, _, err = run(capsys, "evolve", "CartPole-v1", *TINY, "--out", out,
                         "--checkpoint-every", "1", *more)
    assert status == 0, err
    return out


def test_resume_applies_more_generations_and_refuses_conflicts(capsys, files):
    out = run_dir(capsys, files)
    status, _, err = run(capsys, "evolve", "--resume", out, "--population", "50")
    assert_one_message(status, err, "population 50 conflicts with the run")
    status, _, err = run(capsys, "evolve", "CartPole-v1", "--resume", out, "--seed", "0",
                         "--generations", "1")
    assert_one_message(status, err, "already reached generation 2")
    status, _, err = run(capsys, "evolve", "--resume", out, "--generations", "4", "--quiet")
    assert status == 0 and "resuming" in err and "generations 2 -> 4" in err
    assert json.loads((out / "checkpoint.json").read_text())["generation"] == 4
    longer = run_dir(capsys, files, "longer", "--generations", "4")  # uninterrupted
    for name in ("archive.json", "best.basil"):
        assert (longer / name).read_text() == (out / name).read_text(), name


def test_resume_of_a_finished_run_keeps_its_checkpoint(capsys, files):
    out = run_dir(capsys, files)
    before = (out / "checkpoint.json").read_bytes()
    status, _, err = run(capsys, "evolve", "--resume", out, "--quiet")
    assert status == 0, err
    assert (out / "checkpoint.json").read_bytes() == before
    assert (out / "best.basil").is_file()


def test_a_damaged_checkpoint_keeps_the_run_directory(capsys, files):
    out = run_dir(capsys, files)
    state = json.loads((out / "checkpoint.json").read_text())
    del state["config"]
    (out / "checkpoint.json").write_text(json.dumps(state))
    status, _, err = run(capsys, "evolve", "--resume", out)
    assert_one_message(status, err, "is not valid: its 'config' is missing")
    assert "delete the directory" not in err and "other files are intact" in err
    assert (out / "best.basil").is_file()


def test_a_damaged_validation_mean_in_a_checkpoint_is_named(capsys, files):
    out = run_dir(capsys, files)
    state = json.loads((out / "checkpoint.json").read_text())
    assert state["validated"], "the run's validation means are kept"
    state["validated"][0][2] = "high"
    (out / "checkpoint.json").write_text(json.dumps(state))
    status, _, err = run(capsys, "evolve", "--resume", out, "--generations", "3")
    assert_one_message(status, err, "expected a number, got 'high'")


def test_artefacts_follow_the_umask(capsys, files):
    old = os.umask(0o022)
    try:
        out = run_dir(capsys, files)
    finally:
        os.umask(old)
    for name in ("best.basil", "report.md", "archive.json", "checkpoint.json", "archive.png"):
        assert stat.S_IMODE((out / name).stat().st_mode) == 0o644, name


# -- nothing read from a run directory runs code ---------------------------------------


class _Payload:
    def __init__(self, marker: Path):
        self.marker = marker

    def __reduce__(self):
        return (Path.touch, (self.marker,))


def test_a_crafted_checkpoint_or_archive_runs_nothing(capsys, files):
    out = run_dir(capsys, files)
    marker = files / "pwned"
    pickle.loads(pickle.dumps(_Payload(marker)))  # the payload works where unpickled...
    assert marker.exists()
    marker.unlink()
    (out / "checkpoint.json").unlink()
    (out / "checkpoint.pkl").write_bytes(pickle.dumps(_Payload(marker)))
    status, _, err = run(capsys, "evolve", "--resume", out)
    assert_one_message(status, err, "basil no longer reads")
    assert not marker.exists()  # ...but basil never unpickles it

    (out / "checkpoint.pkl").unlink()
    crafted = {"format": "basil-gp checkpoint", "version": 2, "config": {
        "env": "CartPole-v1", "init": ["__import__('os').system('touch pwned')"]}}
    (out / "checkpoint.json").write_text(json.dumps(crafted))
    status, _, err = run(capsys, "evolve", "--resume", out)
    assert status == 2 and "Traceback" not in err and not marker.exists()

    archive = json.loads((out / "archive.json").read_text())
    archive["elites"][0]["text"] = "__import__('os').system('touch pwned')"
    (out / "archive.json").write_text(json.dumps(archive))
    status, shown, _ = run(capsys, "show", out)
    assert status == 0 and "__import__" in shown and not marker.exists()  # shown, not run
    archive["elites"][0]["text"] = {"not": "a string"}
    (out / "archive.json").write_text(json.dumps(archive))
    assert_one_message(*run(capsys, "show", out)[::2], "is not a basil-gp archive")


def test_show_top_must_not_be_negative(capsys, files):
    out = run_dir(capsys, files)
    assert_one_message(*run(capsys, "show", out, "--top", "-1")[::2], "--top must be at least 0")


# -- fuzz -------------------------------------------------------------------------------

PIECES = ["if", "elif", "else", "then", "and", "s", "[", "]", "<", ">", ">=", "==", "0", "1",
          "2", "-0.5", "1e3", "1e999", ".5", "+3", HUGE[:20], "pole_angle", "push_left",
          "iffy", " ", "\n", "\t", "# c\n", "s[0]", "s[9]", "=", "!", "\u00a0", "é", "\x00"]


@seed(20261212)
@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.sampled_from(PIECES), max_size=14), st.sampled_from([None, "CartPole-v1"]))
def test_fuzzed_policy_text_parses_or_gives_one_error(pieces, task):
    text = "".join(pieces)
    try:
        lark = syntax._ToPolicy(text, bg.get_task(task) if task else None).transform(
            syntax._parser().parse(text))
    except Exception:  # noqa: BLE001 - Lark's own view, for comparison only
        lark = None
    try:
        policy = bg.parse(text, task=task)
    except (PolicySyntaxError, PolicyTaskError) as exc:
        assert str(exc)
        fast = syntax._fast_parse(text, bg.get_task(task) if task else None)
        assert fast is None or isinstance(exc, PolicyTaskError)
        return
    assert lark is not None and policy == lark  # the fast path reads as Lark does


@seed(7)
@settings(max_examples=40, deadline=None)
@given(st.binary(max_size=60))
def test_fuzzed_policy_files_are_one_message(tmp_path_factory, data):
    path = tmp_path_factory.mktemp("fuzz") / "p.basil"
    path.write_bytes(data)
    try:
        status = main(["simplify", str(path)])
    except BasilError:  # pragma: no cover - main maps these to status 2
        raise AssertionError("a BasilError escaped main") from None
    assert status in (0, 2)


def test_mutated_valid_policies_round_trip_or_fail_cleanly():
    rng = random.Random(3)
    base = "if s[0] > 0.5 and s[1] < -0.25 then 1\nelif pole_angle > 0 then push_right\nelse 0\n"
    for _ in range(300):
        chars = list(base)
        for _ in range(rng.randint(1, 3)):
            i = rng.randrange(len(chars))
            chars[i] = rng.choice("s[]<>01.eE-+ ifthen#\n")
        text = "".join(chars)
        try:
            policy = bg.parse(text, task="CartPole-v1")
        except (PolicySyntaxError, PolicyTaskError):
            continue
        assert bg.parse(bg.unparse(policy)) == policy


# -- as a user runs it ------------------------------------------------------------------


def test_the_console_script_prints_no_traceback(files):
    basil = Path(sys.executable).parent / "basil"
    out = subprocess.run([str(basil), "eval", str(files / "huge_index.basil"), "--env",
                          "CartPole-v1"], capture_output=True, text=True, timeout=120)
    assert out.returncode == 2 and "Traceback" not in out.stderr and out.stdout == ""


def test_a_megabyte_of_policy_text_parses_in_well_under_two_seconds():
    import time

    rng = random.Random(0)
    rules = [f"elif s[{rng.randrange(4)}] > {rng.uniform(-1, 1)!r} and s[2] < "
             f"{rng.uniform(-1, 1)!r} then {rng.randrange(2)}" for _ in range(15_000)]
    text = "\n".join(["if s[0] > 0 then 1", *rules, "else 0"]) + "\n"
    assert len(text) > 1_000_000
    started = time.perf_counter()
    policy = bg.parse(text, task="CartPole-v1")
    assert time.perf_counter() - started < 2.0  # 1 MB/s at least (about 3 MB/s idle)
    assert policy.n_rules == 15_001
