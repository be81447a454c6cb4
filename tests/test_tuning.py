"""Threshold tuning: the lattice of moves, the race that keeps one, the run that checks it."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

import basil_gp as bg
from basil_gp import make_toolbox, parse
from basil_gp.app.config import RunConfig
from basil_gp.search.tuning import (
    lattice_step,
    set_step,
    shifted_thresholds,
    threshold_moves,
    tune,
)

MOUNTAIN_CAR = ("if s[1] < 0.015 and s[0] > -0.45 then 0 "
                "elif s[1] < 0 and s[0] > -0.9 then 0 else 2")


@settings(deadline=None, max_examples=300)
@given(
    st.lists(st.integers(-400, 400), min_size=1, max_size=12, unique=True),
    st.sampled_from([0.001, 0.0025, 0.05, 0.1, 1.0, 2.0]),
    st.floats(-1.0, 1.0),
    st.integers(2, 12),
)
def test_every_shifted_threshold_is_a_lattice_point_within_one_step_of_the_set(
        ticks, unit, offset, resolution):
    values = sorted(round(t * unit, 6) for t in ticks)
    current = values[len(values) // 2] + offset * set_step(values)
    shifted = shifted_thresholds(values, current, resolution)
    step, reach = lattice_step(values, resolution), set_step(values)
    assert shifted == sorted(set(shifted)) and current not in shifted
    for value in shifted:
        assert abs(value - current) <= reach * (1 + 1e-9)
        assert math.isclose(value / step, round(value / step), abs_tol=1e-6)
    # every lattice point that near is there: about 2 x (reach / step) of them
    assert len(shifted) >= 2 * math.floor(reach / step * (1 - 1e-9)) - 1


def test_a_move_changes_one_threshold_and_nothing_else():
    space = make_toolbox("MountainCar-v0").space
    policy = parse(MOUNTAIN_CAR)
    moves = threshold_moves(policy, space.thresholds)
    assert len(moves) == 4 * 20  # four predicates, ten lattice points either side
    for move in moves:
        assert move.fallback == policy.fallback and len(move) == len(policy)
        changed = [
            (a, b) for r, s in zip(policy, move) for a, b in zip(r.predicates, s.predicates)
            if a != b
        ]
        assert [r.action for r in move] == [r.action for r in policy]
        assert len(changed) == 1
        (old, new), = changed
        assert (new.dim, new.op) == (old.dim, old.op) and new.threshold != old.threshold


def test_tuning_keeps_a_move_only_where_its_paired_gain_is_clear():
    """MountainCar-v0's 4-predicate policy gains from a velocity threshold between two of
    its set's values; CartPole-v1 at 500 on every episode has nothing to gain."""
    tb = make_toolbox("MountainCar-v0", seed=0)
    start = parse(MOUNTAIN_CAR)
    tuned, log = tune(start, tb, rounds=3)
    assert log[0]["accepted"] and log[0]["gain"] > 0 and log[0]["move"] == "tune"
    assert tuned.complexity == start.complexity and tuned.fitness.valid
    returns = bg.evaluate([start, tuned], "MountainCar-v0", seeds=bg.validation_seeds(1000))
    assert returns[1].mean() > returns[0].mean()

    again, log_again = tune(start, make_toolbox("MountainCar-v0", seed=0), rounds=3)
    assert again == tuned and log_again == log  # the same seed, the same tuning

    tb = make_toolbox("CartPole-v1", seed=0)
    solved = parse("if s[2] < -0.02 then 0 elif s[1] > 0.4 then 0 else 1")  # 500 always
    kept, log = tune(solved, tb, rounds=2, stages=(20, 50))
    assert kept == solved and log == [dict(round=0, move="tune", gain=0.0, accepted=False)]


def test_the_run_tunes_the_chosen_policy_and_keeps_only_what_validation_confirms(
        monkeypatch):
    from basil_gp.app import run

    tb = make_toolbox("MountainCar-v0", seed=0, validation_episodes=50)
    chosen = parse(MOUNTAIN_CAR)
    chosen.validation = float(tb.validate([chosen])[0])
    worse = parse("if s[1] < 0.015 and s[0] > -0.45 then 2 "
                  "elif s[1] < 0 and s[0] > -0.9 then 2 else 0")
    monkeypatch.setattr(run, "tune", lambda policy, toolbox, rounds: (
        worse, [{"round": 0, "move": "tune", "gain": 1.0, "accepted": True}]))
    config = RunConfig(env="MountainCar-v0").with_defaults()
    assert config.tune == 8
    best, log = run._tune(chosen, tb, config, tb.spec)
    assert best is chosen and log[0]["undone"]

    monkeypatch.undo()
    best, log = run._tune(chosen, tb, config, tb.spec)
    assert best is not chosen and log[0]["accepted"] and not log[0].get("undone")
    assert best.validation >= chosen.validation

    off = RunConfig(env="MountainCar-v0", tune=0).with_defaults()
    assert run._tune(chosen, tb, off, tb.spec) == (chosen, [])


def test_a_policy_at_the_best_possible_return_is_not_tuned():
    from basil_gp.app import run

    tb = make_toolbox("CartPole-v1", seed=0)
    chosen = parse("if s[3] > 0 then 1 else 0")
    chosen.validation = 500.0
    config = RunConfig(env="CartPole-v1").with_defaults()
    assert run._tune(chosen, tb, config, tb.spec) == (chosen, [])


gym.register("BasilTestTuneCartPole-v0",  # a registered copy: no native kernel
             entry_point="gymnasium.envs.classic_control.cartpole:CartPoleEnv",
             max_episode_steps=50)


def test_gymnasiums_own_envs_get_no_tuning_by_default():
    assert RunConfig(env="BasilTestTuneCartPole-v0").with_defaults().tune == 0
    assert RunConfig(env="CartPole-v1").with_defaults().tune == 8


def test_the_report_shows_the_tuning(tmp_path):
    from basil_gp.app.run import evolve

    config = RunConfig(env="MountainCar-v0", generations=2, population=20,
                       validation_episodes=50, test_episodes=20, patience=None, tune=1,
                       test_elites=0)
    result = evolve(config, tmp_path / "run")
    assert len(result.tuning) == 1 and result.tuning[0]["move"] == "tune"
    report = (tmp_path / "run" / "report.md").read_text()
    assert "| threshold tuning |" in report
    assert np.isfinite(result.test_mean)
