"""The surrogate fitness against its definition, and policy iteration built on it."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from basil_gp import get_task, make_toolbox, parse
from basil_gp.engine import branch_values
from basil_gp.language.policy import Policy, Predicate, Rule
from basil_gp.search.algorithms import ITERATE_FROM, basil
from basil_gp.search.surrogate import (
    Surrogate,
    _shortlist,
    insertions,
    iterate,
    split,
    surrogate_search,
)
from basil_gp.search.toolbox import derived_defaults, task_defaults

WEAK = parse("if s[2] > 0.0 then 1 else 0")  # CartPole: about 40 steps


@pytest.fixture(scope="module")
def data():
    return branch_values(WEAK, "CartPole-v1", range(6), stride=2)


def test_the_gain_is_the_summed_advantages_of_the_new_actions(data):
    other = parse("if s[3] > 0.0 then 1 else 0")
    s = Surrogate(data, WEAK, lam=1.0)
    own = np.array([WEAK.act(o) for o in data.obs])
    new = np.array([other.act(o) for o in data.obs])
    rows = np.arange(len(own))
    expected = (data.returns[rows, new] - data.returns[rows, own]).sum() * 2 / 6
    assert s.gain(WEAK) == 0.0
    assert s.gain(other) == pytest.approx(expected, rel=1e-12)
    assert s.fitness(other) == pytest.approx(expected - 1.0, rel=1e-12)


rule = st.builds(
    lambda preds, action: Rule(tuple(preds), action),
    st.lists(st.builds(Predicate, st.integers(0, 3), st.sampled_from("<>"),
                       st.sampled_from([-0.5, -0.05, 0.0, 0.02, 0.3, 1.0])),
             min_size=1, max_size=3),
    st.integers(0, 1),
)


@given(st.lists(rule, min_size=1, max_size=4), st.integers(0, 1))
@settings(max_examples=60, deadline=None)
def test_the_surrogates_actions_are_policy_act_and_passing_them_changes_nothing(
    data, rules, fallback
):
    policy = Policy(rules, fallback)
    s = Surrogate(data, WEAK, lam=0.5, max_change=0.3)
    acts = s.actions(policy)
    assert acts.tolist() == [policy.act(o) for o in data.obs]
    given = (s.gain(policy, acts), s.fitness(policy, acts), s.changed(policy, acts))
    assert given == (s.gain(policy), s.fitness(policy), s.changed(policy))
    assert s.scored(policy) == (s.fitness(policy), acts.tobytes())


def test_a_trust_radius_refuses_larger_changes(data):
    flip = parse("if s[2] > 0.0 then 0 else 1")  # acts otherwise everywhere
    s = Surrogate(data, WEAK, lam=1.0, max_change=0.1)
    assert s.changed(flip) == 1.0 and s.fitness(flip) == -math.inf
    assert s.fitness(WEAK) == -1.0


def test_surrogate_search_proposes_distinct_better_policies_in_the_search_space(data):
    tb = make_toolbox("CartPole-v1", seed=0)
    s = Surrogate(data, WEAK, lam=1.0)
    found = surrogate_search(WEAK, s, tb, population=40, generations=5, k=6)
    assert 0 < len(found) <= 6
    fitness = [s.fitness(p) for p in found]
    assert fitness == sorted(fitness, reverse=True) and fitness[0] > s.fitness(WEAK)
    signatures = {s.actions(p).tobytes() for p in found}
    assert len(signatures) == len(found) and s.actions(WEAK).tobytes() not in signatures
    assert all(tb.space.admits(p) for p in found)


def all_insertions(policy, space):
    """Every policy made by inserting one rule of one predicate into ``policy``."""
    for position in range(len(policy) + 1):
        for dim, values in enumerate(space.thresholds):
            for threshold in values:
                for op in "<>":
                    for action in range(space.n_actions):
                        rules = list(policy)
                        rules.insert(position, Rule((Predicate(dim, op, threshold),), action))
                        yield Policy(rules, policy.fallback)


def test_insertions_find_the_best_one_rule_insertion_that_brute_force_finds(data):
    tb = make_toolbox("CartPole-v1", seed=0, max_predicates=1)
    s = Surrogate(data, WEAK, lam=1.0)
    best = max(s.fitness(p) for p in all_insertions(WEAK, tb.space))
    found = insertions(WEAK, s, tb.space, k=5)
    assert found and s.fitness(found[0]) == pytest.approx(best, rel=1e-12)
    fitness = [s.fitness(p) for p in found]
    assert fitness == sorted(fitness, reverse=True) and min(fitness) > 0
    assert all(len(p) == len(WEAK) + 1 and tb.space.admits(p) for p in found)
    assert len({s.actions(p).tobytes() for p in found}) == len(found)


def test_insertions_of_two_predicates_keep_within_each_trust_radius(data):
    tb = make_toolbox("CartPole-v1", seed=0, max_predicates=2)
    s = Surrogate(data, WEAK, lam=1.0)
    for radius in (0.05, 0.2):
        found = insertions(WEAK, s, tb.space, trust=(radius,), k=6)
        assert found and all(s.changed(p) <= radius and s.fitness(p) > 0 for p in found)
    assert any(len(p[0].predicates) == 2 for p in insertions(WEAK, s, tb.space, k=20))


def shape(policy, start):
    """Where ``policy`` inserted its rule into ``start``, its action and the variables
    its condition reads."""
    position = next(i for i, rule in enumerate(policy)
                    if i >= len(start) or rule != start[i])
    rule = policy[position]
    return position, rule.action, tuple(sorted(p.dim for p in rule.predicates))


def test_distinct_insertions_keep_the_best_rule_of_each_shape(data):
    tb = make_toolbox("CartPole-v1", seed=0, max_predicates=2)
    s = Surrogate(data, WEAK, lam=1.0)
    every = insertions(WEAK, s, tb.space, k=10_000)
    distinct = insertions(WEAK, s, tb.space, k=10_000, distinct=True)
    shapes = [shape(p, WEAK) for p in distinct]
    assert len(set(shapes)) == len(shapes) > 1
    assert s.fitness(distinct[0]) == pytest.approx(s.fitness(every[0]), rel=1e-12)
    for p in distinct:  # none of its shape does better
        rivals = [s.fitness(q) for q in every if shape(q, WEAK) == shape(p, WEAK)]
        assert all(s.fitness(p) >= f - 1e-9 for f in rivals)


def test_the_shortlist_takes_a_share_from_every_source_then_the_best_of_the_rest(data):
    tb = make_toolbox("CartPole-v1", seed=0, max_predicates=2)
    s = Surrogate(data, WEAK, lam=1.0)
    strong = insertions(WEAK, s, tb.space, k=40)
    weak = sorted(strong, key=s.fitness)[:3]  # a source that gains, but least
    pool = _shortlist(s, [strong, weak, []], 9)
    keys = [s.actions(p).tobytes() for p in pool]
    assert len(pool) == 9 and len(set(keys)) == 9
    assert all(any(s.actions(w).tobytes() == k for k in keys) for w in weak)
    fitness = [s.fitness(p) for p in pool]
    assert fitness == sorted(fitness, reverse=True) and min(fitness) > 0
    assert _shortlist(s, [[WEAK], []], 4) == []  # no gain, no proposal


def test_a_full_rule_list_gets_no_insertions(data):
    tb = make_toolbox("CartPole-v1", seed=0, max_rules=1)
    assert insertions(WEAK, Surrogate(data, WEAK, lam=1.0), tb.space) == []


def test_the_halves_of_a_split_keep_every_point(data):
    halves = [split(data, 0), split(data, 1)]
    assert [h.episodes for h in halves] == [3, 3]
    assert sum(len(h.obs) for h in halves) == len(data.obs)
    both = np.concatenate([h.returns for h in halves])
    assert sum(h.episodes for h in halves) == 6 and len(both) == len(data.obs)
    assert np.array_equal(np.sort(both, axis=None), np.sort(data.returns, axis=None))


def test_iterate_improves_a_weak_policy_and_says_so():
    tb = make_toolbox("CartPole-v1", seed=0)
    better, record = iterate(WEAK, tb, episodes=8, race=(10, 30))
    assert set(record) == {"move", "predicted", "gain", "accepted"}
    assert record["accepted"] and record["gain"] > 0
    assert better is not WEAK and better.n_episodes == 30
    assert better.mean_return > 100  # WEAK lasts about 40 steps


def test_iterate_edits_a_full_rule_list():
    tb = make_toolbox("CartPole-v1", seed=0, max_rules=1)  # WEAK is full: no insertion
    better, record = iterate(WEAK, tb, episodes=8, race=(10, 30))
    assert record["accepted"] and len(better) == 1 and better.mean_return > 100


def test_the_algorithm_iterates_every_k_generations_and_breeds_from_the_result():
    tb = make_toolbox("CartPole-v1", seed=1, iterate_every=2)
    calls = []
    good = parse("if s[3] > 0.0 then 1 else 0")

    def fake_iterate(policy, gen):
        calls.append(gen)
        child = Policy(list(good), good.fallback)
        tb.evaluate_population([child], gen)
        return child

    tb.iterate = fake_iterate
    archive, _ = basil(tb.population(n=10), tb, ngen=4, cxpb=0.5, mutpb=0.9,
                       n_elites=3, verbose=False)
    assert calls == [2, 4]
    assert any(str(e) == str(good) for e in archive)


def test_policy_iteration_starts_from_the_best_by_validation_of_the_fittest():
    tb = make_toolbox("CartPole-v1", seed=3, iterate_every=1, episodes=2)
    archive, starts, lam = tb.archive(), [], tb.config["lam"]

    def fake_iterate(policy, gen):
        fittest = archive.top(ITERATE_FROM)
        scores = tb.validate(fittest) - lam * np.array([p.complexity for p in fittest])
        assert any(p is policy for p in fittest)
        starts.append((tb.validate([policy])[0] - lam * policy.complexity, scores.max(),
                       policy is archive.best_elite))
        return None

    tb.iterate = fake_iterate
    basil(tb.population(n=20), tb, ngen=6, cxpb=0.5, mutpb=0.9, archive=archive,
          verbose=False)
    assert len(starts) == 6 and all(score == best for score, best, _ in starts)
    assert not all(leader for *_, leader in starts)  # two search episodes mislead


def test_a_run_with_policy_iteration_resumes_to_the_uninterrupted_archive(tmp_path):
    from basil_gp.app.config import RunConfig
    from basil_gp.app.run import evolve

    def config(generations):
        return RunConfig(env="CartPole-v1", seed=2, population=12, generations=generations,
                         episodes=2, validation_episodes=20, test_episodes=5, target=1e9,
                         iterate_every=1, checkpoint_every=1, improve=0, test_elites=0)

    evolve(config(1), tmp_path / "cut")
    resumed = evolve(config(2), tmp_path / "cut", resume=True)
    full = evolve(config(2), tmp_path / "full")
    assert resumed.archive == full.archive and str(resumed.best) == str(full.best)


def test_an_iterated_policy_joins_a_behavioural_archive_where_it_behaves():
    tb = make_toolbox("CartPole-v1", seed=0, descriptor="behaviour")
    better = tb.iterate(parse("if s[2] > 0.0 then 1 else 0"), 1)
    assert better is not None and better.behaviour is not None
    twin = Policy(list(better), better.fallback)
    tb.evaluate_population([twin], 1)  # the generation's episodes, as the population's
    assert better.behaviour == pytest.approx(twin.behaviour, rel=1e-12)
    archive = tb.archive()
    assert archive.update([better]) == 1


def test_a_task_without_a_kernel_gets_policy_iteration_by_default():
    lander = task_defaults("LunarLander-v3")
    assert (lander["iterate_every"], lander["branch_hold"], lander["branch_horizon"]) == (
        1, 15, 0)
    assert task_defaults("CartPole-v1")["iterate_every"] == 0

    import gymnasium as gym

    def no_fps():
        env = gym.make("CartPole-v1")
        env.unwrapped.metadata = {}
        return env

    assert derived_defaults(get_task(no_fps)) == dict(
        lam=0.12, iterate_every=1, branch_points=24, branch_hold=1, branch_horizon=0,
        validation_episodes=400)


class _Noisy:
    """An evaluator whose policies' returns are a true mean (by rule count) plus an
    episode's own noise (a standard deviation of 110, the same for every policy) and
    a policy's (40), fixed by policy and seed."""

    lam = 0.0

    def __init__(self):
        self.calls: list[tuple[int, int]] = []

    def returns(self, policies, seeds, map=map, references=None):
        self.calls.append((len(policies), len(seeds)))
        rows = [[{0: 0.0, 1: 5.0, 2: -30.0}[len(p)]
                 + np.random.default_rng([99, int(s)]).normal(0, 110)
                 + np.random.default_rng([len(p), 0, int(s)]).normal(0, 40) for s in seeds]
                for p in policies]
        return np.array(rows, dtype=np.float64), None


def test_a_race_runs_only_the_finalists_still_ahead_on_until_one_is_significant():
    from types import SimpleNamespace

    from basil_gp.search.edits import _race

    base = Policy([], 0)
    ahead, behind = parse("if s[0] > 0 then 1 else 0"), parse(
        "if s[0] > 0 then 1 elif s[1] > 0 then 1 else 0")
    seeds = np.arange(600)
    plain = SimpleNamespace(evaluator=_Noisy(), map=map)
    assert _race([base, ahead, behind], seeds, plain, 1.5, stages=(10, 100), halving=1)[0] == 0
    longer = SimpleNamespace(evaluator=_Noisy(), map=map)
    pick, bound, returns = _race([base, ahead, behind], seeds, longer, 1.5, stages=(10, 100),
                                 halving=1, extend=(250, 600))
    assert pick == 1 and bound > 0 and len(returns) == 600
    assert longer.evaluator.calls[2][0] == 2  # the policy behind ran no further than 100
