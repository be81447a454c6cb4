"""LunarLander-v3 (Box2D) on the generic Gymnasium path: names, equivalence, evolution,
the process pool and the message when the box2d extra is missing. Kept to seconds."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import numpy as np
import pytest

import basil_gp as bg
from basil_gp import algorithms
from basil_gp.app.cli import main
from basil_gp.base import tasks
from basil_gp.base.errors import TaskError

needs_box2d = pytest.mark.skipif(
    importlib.util.find_spec("Box2D") is None,
    reason='needs the box2d extra: pip install "basil-gp[box2d]"',
)

TASK = "LunarLander-v3"
SEED_FILE = Path(__file__).resolve().parents[1] / "bench" / "lunarlander_seed.basil"
needs_seed_file = pytest.mark.skipif(
    not SEED_FILE.is_file(), reason=f"the hand-written seed policy is not here ({SEED_FILE})"
)


@needs_box2d
def test_names_parse_and_print():
    text = (
        "if left_leg_contact > 0.5 and right_leg_contact > 0.5 then noop\n"
        "elif vy < -0.3 and y < 0.8 then fire_main\n"
        "elif angle > 0.1 and angular_velocity > -0.2 then fire_right\n"
        "elif x < -0.2 and vx < 0.1 then fire_left\n"
        "else noop\n"
    )
    policy = bg.parse(text, task=TASK)
    assert [r.action for r in policy] == [0, 2, 3, 1] and policy.fallback == 0
    assert {p.dim for r in policy for p in r.predicates} == set(range(8))
    assert bg.unparse(policy, TASK, names=True) == text
    assert bg.parse(bg.unparse(policy)) == policy
    spec = bg.get_task(TASK)
    assert spec.obs_names == ("x", "y", "vx", "vy", "angle", "angular_velocity",
                              "left_leg_contact", "right_leg_contact")
    assert spec.action_names == ("noop", "fire_left", "fire_main", "fire_right")
    assert (spec.max_episode_steps, spec.reward_threshold) == (1000, 200)
    with pytest.raises(bg.PolicySyntaxError, match="angel"):
        bg.parse("if angel > 0 then noop else noop", task=TASK)


@needs_box2d
@needs_seed_file
def test_threshold_sets_suit_the_ranges():
    sets = bg.threshold_sets(TASK)
    assert len(sets) == 8
    assert min(sets[1]) <= 0.0 and max(sets[1]) >= 1.4  # from the pad to the start height
    assert 0.0 in sets[4] and max(sets[4]) <= 1.0  # tilt: a few tenths of a radian
    assert sets[6] == sets[7] == (0.5,)  # a leg touches or not
    policy = bg.parse(SEED_FILE.read_text(), task=TASK)
    tb = bg.make_toolbox(TASK, seed=0)
    assert tb.space.admits(policy)  # the hand-written seed fits the default search space


@needs_box2d
@needs_seed_file
def test_generic_path_matches_a_gymnasium_step_loop():
    import gymnasium as gym

    policies = [bg.parse(SEED_FILE.read_text(), task=TASK),
                bg.parse("if vy < -0.2 then fire_main elif angle > 0 then fire_right else 1",
                         task=TASK)]
    seeds = [3, 11, 1_000_000]
    expected = np.zeros((len(policies), len(seeds)))
    env = gym.make(TASK)
    for i, policy in enumerate(policies):
        for j, seed in enumerate(seeds):
            obs, _ = env.reset(seed=seed)
            done = False
            while not done:
                obs, reward, terminated, truncated, _ = env.step(policy.act(obs))
                expected[i, j] += reward
                done = terminated or truncated
    env.close()
    got = bg.evaluate(policies, TASK, seeds=seeds, max_batch=2)
    np.testing.assert_array_equal(got, expected)


@needs_box2d
@needs_seed_file
def test_two_generations_evolve_and_keep_the_archive():
    tb = bg.make_toolbox(TASK, seed=1, episodes=2, validation_episodes=2, descriptor="behaviour")
    assert tb.config["max_rules"] == 12 and tb.config["max_predicates"] == 3
    population = tb.seed_population([SEED_FILE.read_text()], 6)
    archive, log = algorithms.basil(population, tb, ngen=2, cxpb=0.5,
                                    mutpb=0.9, n_elites=2, verbose=False)
    assert len(log) == 2 and len(archive) >= 1
    assert archive.labels == ("x", "vy")  # mean horizontal position, mean descent speed
    assert all(tb.space.admits(e) for e in archive)


@needs_box2d
@needs_seed_file
def test_cli_evolve_with_workers(tmp_path):
    out = tmp_path / "run"
    code = main(["evolve", TASK, "--workers", "2", "--population", "6", "--generations", "2",
                 "--episodes", "2", "--validation-episodes", "2", "--test-episodes", "2",
                 "--elites", "2", "--test-elites", "2", "--init", str(SEED_FILE),
                 "--out", str(out), "--quiet"])
    assert code == 0
    archive = json.loads((out / "archive.json").read_text())
    tested = [e for e in archive["elites"] if "test" in e]
    assert len(tested) == min(2, len(archive["elites"]))
    best = bg.parse((out / "best.basil").read_text())
    assert len(best) <= 12


@pytest.fixture
def without_box2d(monkeypatch):
    """Make ``import Box2D`` fail, as on a machine without the extra."""
    for name in list(sys.modules):
        if name == "Box2D" or name.startswith(("Box2D.", "gymnasium.envs.box2d")):
            monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "Box2D", None)
    tasks._spec_for.cache_clear()
    yield
    tasks._spec_for.cache_clear()


def test_missing_extra_names_it(without_box2d, capsys):
    with pytest.raises(TaskError, match=r'pip install "basil-gp\[box2d\]"'):
        bg.get_task(TASK)
    assert main(["evolve", TASK, "--generations", "1", "--quiet"]) == 2
    assert 'needs Box2D, which is not installed; install the box2d extra: pip install ' \
           '"basil-gp[box2d]"' in capsys.readouterr().err
