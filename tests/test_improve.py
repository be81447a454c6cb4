"""Branch values against Gymnasium itself, and the advantage-guided edits built on them."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from basil_gp import ConfigError, evaluate, make_toolbox, parse
from basil_gp.app.config import RunConfig
from basil_gp.engine import branch_values
from basil_gp.search.edits import _Scorer, improve, propose

POLICIES = {
    "CartPole-v1": "if s[2] > 0.0 then 1\nelif s[3] > 0.5 then 1\nelse 0",
    "MountainCar-v0": "if s[1] > 0.0 then 2 else 0",
    "Acrobot-v1": "if s[4] < -1.0 then 2\nelif s[4] > 1.0 then 0\nelif s[5] < 0.0 then 0\nelse 2",
}


def _gym_branch(task: str, policy, seed: int, step: int, action: int) -> float:
    """The return of ``policy`` on ``reset(seed)`` with ``action`` forced at ``step``."""
    env = gym.make(task)
    obs, _ = env.reset(seed=seed)
    total, t, done = 0.0, 0, False
    while not done:
        a = action if t == step else policy.act(obs)
        obs, reward, terminated, truncated, _ = env.step(a)
        total += float(reward)
        done = terminated or truncated
        t += 1
    return total


@pytest.mark.parametrize("task", sorted(POLICIES))
def test_branch_values_are_gymnasiums_returns(task):
    policy = parse(POLICIES[task])
    seeds = [3, 4]
    data = branch_values(policy, task, seeds, stride=7)
    returns = evaluate(policy, task, seeds=seeds)[0]
    own = np.array([policy.act(o) for o in data.obs])
    assert np.array_equal(data.returns[np.arange(len(own)), own], returns[data.episode])
    assert (data.step % 7 == 0).all() and data.episodes == 2
    rng = np.random.default_rng(0)
    for n in rng.choice(len(own), size=3, replace=False):
        other = (own[n] + 1) % data.returns.shape[1]
        expected = _gym_branch(task, policy, seeds[data.episode[n]], data.step[n], other)
        assert data.returns[n, other] == expected


gym.register(
    "BasilTestShortCartPole-v0",
    entry_point="gymnasium.envs.classic_control.cartpole:CartPoleEnv",
    max_episode_steps=50,
    kwargs={"sutton_barto_reward": False},
)


def test_a_task_without_a_native_kernel_branches_in_gymnasium():
    """A re-registered id has no kernel: its branches replay in Gymnasium's envs and
    give the brute-force returns."""
    policy = parse("if s[2] > 0 then 1 else 0")
    data = branch_values(policy, "BasilTestShortCartPole-v0", [0, 1], stride=5)
    assert data.exact and (data.step % 5 == 0).all()
    for n in range(0, len(data.obs), 3):
        for action in (0, 1):
            expected = _gym_branch("BasilTestShortCartPole-v0", policy,
                                   [0, 1][data.episode[n]], data.step[n], action)
            assert data.returns[n, action] == expected


def test_branch_values_fall_back_to_gymnasium_without_exact_compiled_math(monkeypatch):
    """Where the compiled kernels would not give Gymnasium's bits, branch values replay
    in Gymnasium's envs instead: the same values."""
    import basil_gp.engine.numba_kernels as jit

    policy = parse(POLICIES["CartPole-v1"])
    expected = branch_values(policy, "CartPole-v1", [0], stride=9)
    monkeypatch.setattr(jit, "jit_ready", lambda: False)
    fallback = branch_values(policy, "CartPole-v1", [0], stride=9)
    assert np.array_equal(fallback.returns, expected.returns)
    assert np.array_equal(fallback.obs, expected.obs)


def _actions(policy, obs) -> np.ndarray:
    return np.array([policy.act(o) for o in obs])


@pytest.mark.parametrize("task", ["CartPole-v1", "Acrobot-v1"])
def test_predicted_gain_is_the_sum_of_advantages(task):
    """With no caution (z = 0), an edit's predicted gain is exactly its summed advantages
    over the recorded states, per episode, less λ per added predicate, whatever the move."""
    tb = make_toolbox(task, seed=0, max_rules=4)
    policy = parse(POLICIES[task], task=task)
    data = branch_values(policy, task, range(30))
    lam = 0.25
    found = list(_Scorer(policy, data, tb.space, lam, z=0.0).proposals(k=5))
    assert {p.move for p in found} == {"replace", "insert", "remove", "split", "fallback"}
    rows = np.arange(len(data.obs))
    old = data.returns[rows, _actions(policy, data.obs)]
    for proposal in found:
        new = data.returns[rows, _actions(proposal.policy, data.obs)]
        added = proposal.policy.complexity - policy.complexity
        expected = (new - old).sum() / data.episodes - lam * added
        assert proposal.gain == pytest.approx(expected, abs=1e-3)
    best = propose(policy, data, tb.space, lam, k=5, z=0.0)
    assert [p.gain for p in best] == sorted((p.gain for p in found if p.gain > 0), reverse=True)[:5]
    assert all(tb.space.admits(p.policy) for p in best)


@pytest.mark.parametrize("kept", [(1, 3), (0, 2)])
def test_per_episode_sums_are_each_episodes_own_and_zero_without_rows(kept):
    """A proposal's per-episode totals: each episode's rows summed, an episode whose
    states are all left out (first, between or last) at 0."""
    tb = make_toolbox("Acrobot-v1", seed=0)
    policy = parse(POLICIES["Acrobot-v1"])
    data = branch_values(policy, "Acrobot-v1", range(4))
    scorer = _Scorer(policy, data, tb.space, 0.25, z=0.0)
    rows = np.isin(data.episode, kept)
    values = np.random.default_rng(0).standard_normal((3, rows.sum())).astype(np.float32)
    sums = scorer._episode_sums(rows, values)
    episode = data.episode[rows]
    expected = [[row[episode == e].sum(dtype=np.float64) for e in range(4)] for row in values]
    assert sums.shape == (3, 4)
    np.testing.assert_allclose(sums, expected, rtol=1e-12, atol=0)
    assert not sums[:, [e for e in range(4) if e not in kept]].any()


def test_proposals_keep_an_exact_rule_count():
    tb = make_toolbox("Acrobot-v1", seed=0, n_rules=3)
    policy = parse(POLICIES["Acrobot-v1"])
    found = propose(policy, branch_values(policy, "Acrobot-v1", range(20)), tb.space, 0.25,
                    k=30, z=0.0)
    assert found and all(len(p.policy) == 3 for p in found)
    assert {p.move for p in found} <= {"replace", "fallback"}


def test_splits_are_two_narrowed_copies_of_a_rule():
    """A split replaces a rule ``R -> a`` by ``R and p1 -> a`` then ``R and p2 -> a`` (the
    shape of bench/acrobot_best.basil against the dead-zone policy it came from)."""
    tb = make_toolbox("Acrobot-v1", seed=0)
    policy = parse(POLICIES["Acrobot-v1"])
    data = branch_values(policy, "Acrobot-v1", range(50))
    splits = [p for p in _Scorer(policy, data, tb.space, 0.25, z=0.0).proposals(k=5)
              if p.move == "split"]
    assert len(splits) == 5 * 3  # five per rule of one predicate
    for proposal in splits:
        new = proposal.policy
        i = next(j for j in range(len(policy)) if new[j] != policy[j])
        rule = policy[i]
        assert len(new) == len(policy) + 1 and new[i + 2 :] == policy[i + 1 :]
        for copy in new[i : i + 2]:
            assert copy.action == rule.action and copy.predicates[:-1] == rule.predicates
        assert new[i].predicates[-1] != new[i + 1].predicates[-1]


def test_improve_is_reproducible_and_improves():
    tb = make_toolbox("CartPole-v1", seed=3)
    start = parse("if s[2] > 0 then 1 else 0")
    first, log = improve(start, tb, rounds=3)
    again, _ = improve(start, make_toolbox("CartPole-v1", seed=3), rounds=3)
    assert first.key() == again.key()
    assert log[0]["accepted"] and log[0]["gain"] > 0
    assert tb.space.admits(first)
    seeds = range(2_000_000, 2_000_200)
    assert evaluate(first, "CartPole-v1", seeds=seeds).mean() > evaluate(
        start, "CartPole-v1", seeds=seeds
    ).mean()


def test_improve_setting_is_checked():
    with pytest.raises(ConfigError, match="improve must be an integer >= 0"):
        RunConfig(env="Acrobot-v1", improve=-1).check()


def test_basil_breeds_from_what_improve_returns():
    """``improve_every``: the algorithm asks ``toolbox.improve`` for a better best elite,
    offers it to the archive and breeds from it."""
    from basil_gp import algorithms

    tb = make_toolbox("CartPole-v1", seed=0)
    asked = []
    better = parse("if s[3] > 0.0 then 1 else 0")
    better.fitness.values, better.mean_return, better.n_episodes = (499.0,), 500.0, 5

    def fake_improve(policy, generation):
        asked.append(generation)
        return tb.clone(better) if generation == 2 else None

    tb.register("improve", fake_improve)
    bred = {}

    def keep(gen, population, archive, logbook):
        bred[gen] = [p.key() for p in population]

    archive, _ = algorithms.basil(tb.population(n=20), tb, ngen=4, cxpb=0.5,
                                  mutpb=0.9, n_elites=5, verbose=False, target=1e9,
                                  improve_every=2, on_generation=keep)
    assert asked == [2, 4]
    assert any(e.key() == better.key() for e in archive)
    assert better.key() in bred[2] and better.key() not in bred[1]  # an elite from gen 2


def test_basil_asks_for_edits_only_when_the_search_stalls():
    """``improve_stall``: after every k generations without a better validation score
    (here every generation after the first, with an unreachable target and a population
    that cannot get better), the best elite gets edits, ``stall_rounds`` rounds."""
    from basil_gp import algorithms

    tb = make_toolbox("CartPole-v1", seed=0, stall_rounds=3)
    asked = []

    def fake_improve(policy, generation, rounds=1):
        asked.append((generation, rounds))
        return None

    tb.register("improve", fake_improve)
    stuck = [parse("if s[0] > 9.0 then 1 else 0") for _ in range(10)]
    tb.register("mutate", lambda child: (child,))
    tb.register("mate", lambda a, b: (a, b))
    _, log = algorithms.basil(stuck, tb, ngen=7, cxpb=0.5, mutpb=0.9,
                              n_elites=3, verbose=False, target=1e9, improve_stall=2)
    assert len(set(log.select("val"))) == 1  # no progress after generation 1
    # stale is 1 after gen 2, 2 after gen 3, ...: edits in the generation after 2 and 4
    assert asked == [(4, 3), (6, 3)]


def test_evolve_applies_the_edits_and_reports_them(tmp_path):
    from basil_gp.app.run import evolve

    settings = dict(env="Acrobot-v1", population=20, generations=2, episodes=2,
                    validation_episodes=50, test_episodes=20, patience=None)
    result = evolve(RunConfig(**settings, improve=1), tmp_path / "on")
    assert len(result.edits) == 1 and set(result.edits[0]) >= {"move", "gain", "accepted"}
    assert "| advantage-guided edits | " in (tmp_path / "on" / "report.md").read_text()
    off = evolve(RunConfig(**settings, improve=0), tmp_path / "off")
    assert off.edits == []
    assert "| advantage-guided edits | none |" in (tmp_path / "off" / "report.md").read_text()


def test_the_final_edits_keep_the_best_of_their_starts(monkeypatch):
    from basil_gp.app import run

    tb = make_toolbox("Acrobot-v1", seed=0)
    starts = [parse(t) for t in ("if s[4] > 0 then 0 else 2", "if s[5] > 0 then 2 else 0",
                                 "if s[4] > 0 and s[5] < 0 then 0 else 2")]
    for start, validation in zip(starts, (-80.0, -81.0, -82.0)):
        start.validation = validation
    after = {0: -80.0, 1: -77.0, 2: -76.9}  # the third gains most, but is one predicate longer

    def edited(chosen, toolbox, config, spec):
        i = starts.index(chosen)
        better = toolbox.clone(chosen)
        better.validation = after[i]
        return better, [{"start": i}]

    monkeypatch.setattr(run, "_improve", edited)
    config = RunConfig(env="Acrobot-v1").with_defaults()
    best, log = run._improve_best(starts, tb, config, tb.spec)
    assert log == [{"start": 1}] and best.validation == -77.0  # -76.9 - 0.25 < -77.0
    assert config.improve_starts == 3
    assert RunConfig(env="CartPole-v1").with_defaults().improve_starts == 1


def test_the_final_edits_accept_at_a_lower_bar_and_keep_only_what_validation_confirms(
        monkeypatch):
    from basil_gp.app import run
    from basil_gp.search import edits

    tb = make_toolbox("Acrobot-v1", seed=0, validation_episodes=50)
    chosen = parse("if s[4] > 0 then 0 else 2")
    chosen.validation = float(tb.validate([chosen])[0])
    worse = parse("if s[4] > 0 then 2 else 0")  # the opposite torque: far worse
    asked = {}

    def fake_improve(policy, toolbox, rounds, **settings):
        asked.update(settings)
        return worse, [{"move": "replace", "accepted": True}]

    monkeypatch.setattr(run, "improve", fake_improve)
    config = RunConfig(env="Acrobot-v1", improve=2).with_defaults()
    best, log = run._improve(chosen, tb, config, tb.spec)
    assert asked == {"significance": run.FINAL_SIGNIFICANCE} and run.FINAL_SIGNIFICANCE < (
        edits.SIGNIFICANCE)
    assert best is chosen and log == [{"move": "replace", "accepted": True, "undone": True}]


def test_edits_proposed_from_gymnasiums_branches_are_the_kernels_edits():
    """Forced through Gymnasium, the branch values are the kernel's, bit for bit, so the
    edits proposed from them are the same."""
    tb = make_toolbox("CartPole-v1", seed=0)
    policy = parse(POLICIES["CartPole-v1"])
    native = branch_values(policy, "CartPole-v1", range(4), stride=3)
    generic = branch_values(policy, "CartPole-v1", range(4), stride=3, backend="gymnasium")
    assert generic.exact
    found = [propose(policy, data, tb.space, 1.0, 16) for data in (native, generic)]
    assert [(p.policy, p.gain, p.move) for p in found[0]] == [
        (p.policy, p.gain, p.move) for p in found[1]
    ]
    assert found[0]  # some edits gain


def test_edits_run_on_a_task_without_a_native_kernel(tmp_path):
    from basil_gp.app.run import evolve

    config = RunConfig(env="BasilTestShortCartPole-v0", improve=1, generations=1, population=10,
                       validation_episodes=20, test_episodes=10, patience=None)
    result = evolve(config, tmp_path / "run")
    assert len(result.edits) == 1 and set(result.edits[0]) >= {"move", "gain", "accepted"}


WARM_CHECK = """
from basil_gp import parse
from basil_gp.engine import branch_values, evaluate, numba_kernels
from basil_gp.engine.rollouts import warm_up

warm_up("{task}")
kernels = (numba_kernels._rollout, numba_kernels._branch_values)
warm = [len(k.signatures) for k in kernels]
policy = parse("if s[0] > 0 and s[1] < 0 then 1 else 0")
evaluate([policy], "{task}", episodes=2)
branch_values(policy, "{task}", [3, 4])
print(warm, [len(k.signatures) for k in kernels])
"""


@pytest.mark.parametrize("task", ["MountainCar-v0", "Acrobot-v1"])
def test_warm_up_loads_every_kernel_the_search_and_the_edits_use(task):
    # a fresh process: nothing loaded before warm_up; the search and the edits then
    # call the kernels with the very types warm_up compiled (no new signature)
    import subprocess
    import sys

    from basil_gp.engine.numba_kernels import jit_ready

    if not jit_ready():
        pytest.skip("the compiled kernels are not in use on this machine")
    done = subprocess.run([sys.executable, "-c", WARM_CHECK.format(task=task)],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split("\n")[0] == "[1, 1] [1, 1]"
