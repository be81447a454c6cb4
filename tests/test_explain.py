"""Explaining a policy: traces against Gymnasium, rule usage, pruning, GIFs, the extra."""

from __future__ import annotations

import collections
import json
import random
import sys

import gymnasium as gym
import numpy as np
import pytest

import basil_gp as bg
from basil_gp.app.explain import PruneReport, RuleUsage, prune_unused, rule_usage, trace
from basil_gp.base.errors import BasilError
from basil_gp.base.tasks import threshold_sets
from basil_gp.engine import evaluate
from basil_gp.search.operators import SearchSpace, random_policy

CARTPOLE = "if s[3] > 0.3 then 1 elif s[2] > 0 and s[3] > -0.3 then 1 else 0"
MOUNTAINCAR = "if s[1] > 0 then 2 elif s[0] < -0.5 and s[1] > -0.005 then 2 else 0"


def gymnasium_loop(policy, task, seed, steps=None):
    """The reference: a plain Gymnasium step loop with ``policy.act``."""
    env = gym.make(task)
    obs, _ = env.reset(seed=seed)
    states, actions, rewards, total = [], [], [], 0.0
    while steps is None or len(actions) < steps:
        action = policy.act(obs)
        states.append([float(x) for x in obs])
        obs, reward, terminated, truncated, _ = env.step(action)
        total += float(reward)
        actions.append(action)
        rewards.append(total)
        if terminated or truncated:
            break
    env.close()
    return states, actions, rewards


@pytest.mark.parametrize(
    "task, text, seed, steps",
    [
        ("CartPole-v1", CARTPOLE, 3, None),
        ("CartPole-v1", "if s[3] > 0 then 1 else 0", 11, None),
        ("MountainCar-v0", MOUNTAINCAR, 5, 120),
        ("Acrobot-v1", "if s[4] < 0 then 2 else 0", 2, 60),
    ],
)
def test_trace_matches_a_gymnasium_loop(task, text, seed, steps):
    policy = bg.parse(text)
    t = trace(policy, task, seed=seed, steps=steps)
    states, actions, rewards = gymnasium_loop(policy, task, seed, steps)
    assert [s.action for s in t.steps] == actions
    assert [s.reward for s in t.steps] == rewards
    assert [s.state for s in t.steps] == states
    assert [s.step for s in t.steps] == list(range(len(actions)))
    firing = [policy.firing_rule(s) for s in states]
    assert [s.rule for s in t.steps] == [None if i is None else i + 1 for i in firing]
    assert t.episode_return == (rewards[-1] if rewards else 0.0)
    spec = bg.get_task(task)
    assert [s.action_name for s in t.steps] == [spec.action_name(a) for a in actions]
    if steps is not None:
        assert len(t.steps) <= steps


def test_trace_dict_is_json_and_format_has_a_line_per_step():
    policy = bg.parse(CARTPOLE)
    t = trace(policy, "CartPole-v1", seed=0, steps=30)
    data = json.loads(json.dumps(t.to_dict()))
    assert set(data) == {"env", "seed", "return", "steps"}
    assert (data["env"], data["seed"], data["return"]) == ("CartPole-v1", 0, 30.0)
    assert len(data["steps"]) == 30
    for step in data["steps"]:
        assert set(step) == {"step", "state", "rule", "action", "action_name", "reward"}
        assert len(step["state"]) == 4 and all(isinstance(x, float) for x in step["state"])
        assert step["rule"] in (None, 1, 2)
    assert data["steps"][-1]["reward"] == 30.0
    lines = t.format().splitlines()
    assert len(lines) == 31 and "the cap" in lines[-1]
    assert all("pole_angle=" in line for line in lines[:-1])
    assert any("rule 2: pole_angle > 0.0 and pole_angular_velocity > -0.3" in ln for ln in lines)
    assert any("else -> push_left" in line for line in lines)


def test_trace_of_an_ended_episode_says_so():
    t = trace(bg.parse("if s[0] > 10 then 1 else 1"), "CartPole-v1", seed=0)
    assert t.terminated and not t.truncated and len(t.steps) < 50
    assert "terminal state" in t.format().splitlines()[-1]


def test_rule_usage_counts_sum_to_the_steps():
    policy = bg.parse("if s[0] > 10 then 0\n" + CARTPOLE.replace("if", "elif", 1))
    usage = rule_usage(policy, "CartPole-v1", episodes=50, seed=1_000)
    details = evaluate([policy], "CartPole-v1", episodes=50, seed=1_000, details=True)
    assert isinstance(usage, RuleUsage)
    assert sum(usage.counts) + usage.fallback == usage.steps == int(details.lengths.sum())
    assert usage.never_fired == (1,)
    assert usage.counts[0] == 0 and usage.counts[1] > 0 and usage.fallback > 0
    assert sum(usage.fractions) + usage.fallback_fraction == pytest.approx(1.0)
    assert list(usage.returns) == details.returns[0].tolist()
    text = usage.format()
    assert "never fired: rule 1" in text and "50 episodes" in text
    data = json.loads(json.dumps(usage.to_dict()))
    assert data["never_fired"] == [1] and len(data["rules"]) == 3


def test_rule_usage_agrees_with_traces():
    policy = bg.parse(MOUNTAINCAR)
    usage = rule_usage(policy, "MountainCar-v0", episodes=3, seed=40)
    seen = collections.Counter(
        s.rule for i in range(3) for s in trace(policy, "MountainCar-v0", seed=40 + i).steps
    )
    assert usage.counts == (seen[1], seen[2]) and usage.fallback == seen[None]


def random_policies(task, n, seed):
    spec = bg.get_task(task)
    space = SearchSpace(threshold_sets(spec), spec.n_actions, max_rules=5, init_rules=5)
    rng = random.Random(seed)
    return [random_policy(rng, space) for _ in range(n)]


@pytest.mark.parametrize(
    "task, rng_seed", [("CartPole-v1", 0), ("MountainCar-v0", 1), ("Acrobot-v1", 2)]
)
def test_pruning_never_changes_a_return(task, rng_seed):
    episodes, seed = 40, 1_000_000
    for policy in random_policies(task, 8, seed=rng_seed):
        pruned, report = prune_unused(policy, task, episodes=episodes, seed=seed)
        before, after = evaluate([policy, pruned], task, episodes=episodes, seed=seed)
        assert np.array_equal(before, after)
        assert isinstance(report, PruneReport) and len(pruned) >= 1
        assert len(pruned) == len(policy) - len(report.removed)
        assert set(report.removed) <= set(report.usage.never_fired)
        assert report.format()


def test_pruning_drops_a_rule_that_never_fires():
    policy = bg.parse("if s[0] > 10 then 0\n" + CARTPOLE.replace("if", "elif", 1))
    pruned, report = prune_unused(policy, "CartPole-v1", episodes=20)
    assert pruned == bg.parse(CARTPOLE) and report.pruned and report.removed == (1,)
    assert "dropped rule 1" in report.format()
    assert len(policy) == 3  # the original is not changed


def test_pruning_keeps_the_original_when_a_return_would_change(monkeypatch):
    import basil_gp.engine as engine

    real = engine.evaluate

    def shifted(policies, task, *args, details=False, **kwargs):
        out = real(policies, task, *args, details=details, **kwargs)
        return out if details else out + 1.0  # the candidate's returns "change"

    monkeypatch.setattr(engine, "evaluate", shifted)
    policy = bg.parse("if s[0] > 10 then 0\n" + CARTPOLE.replace("if", "elif", 1))
    kept, report = prune_unused(policy, "CartPole-v1", episodes=10)
    assert kept == policy and kept is not policy
    assert not report.pruned and report.returns_unchanged is False and report.removed == ()
    assert "kept the original" in report.format()


def test_pruning_with_nothing_unused():
    policy = bg.parse(CARTPOLE)
    same, report = prune_unused(policy, "CartPole-v1", episodes=10)
    assert same == policy and not report.pruned
    assert report.format().startswith("nothing to prune")


def count_frames(path):
    from PIL import Image, ImageSequence

    with Image.open(path) as im:
        return sum(1 for _ in ImageSequence.Iterator(im))


def test_gif_has_one_frame_per_step_plus_the_first(tmp_path):
    pytest.importorskip("PIL")
    pytest.importorskip("pygame")
    from basil_gp.app.render import render_gif

    policy = bg.parse(CARTPOLE)
    path = tmp_path / "episode.gif"
    t = render_gif(policy, "CartPole-v1", path, seed=0, steps=12)
    assert len(t.steps) == 12 and count_frames(path) == 13
    short = tmp_path / "short.gif"
    t = render_gif(bg.parse("if s[0] > 10 then 1 else 1"), "CartPole-v1", short, seed=1)
    assert t.terminated and count_frames(short) == len(t.steps) + 1
    assert t.to_dict() == trace(bg.parse("if s[0] > 10 then 1 else 1"), "CartPole-v1", 1).to_dict()


@pytest.mark.parametrize("module", ["PIL", "pygame"])
def test_missing_render_extra_names_the_install(monkeypatch, tmp_path, module):
    from basil_gp.app.render import MissingExtraError, render_gif

    monkeypatch.setitem(sys.modules, module, None)
    with pytest.raises(MissingExtraError) as info:
        render_gif(bg.parse(CARTPOLE), "CartPole-v1", tmp_path / "x.gif", steps=2)
    assert isinstance(info.value, BasilError) and isinstance(info.value, ImportError)
    assert 'pip install "basil-gp[render]"' in str(info.value)
    assert ("Pillow" if module == "PIL" else "pygame") in str(info.value)
    assert not (tmp_path / "x.gif").exists()
