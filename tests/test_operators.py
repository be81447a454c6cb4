"""Operators keep every invariant of the search space over many random applications."""

from __future__ import annotations

import copy
import random

import numpy as np
import pytest

import basil_gp as bg
from basil_gp.search.operators import (
    MUTATIONS,
    SearchSpace,
    crossover,
    mutate,
    neighbour_threshold,
    random_policy,
)

SETS = ((-1.0, -0.5, 0.0, 0.5, 1.0), (-0.2, 0.0, 0.2), (0.0, 1.0), (-3.0, 3.0))


def fits_sets(policy, space):
    return all(p.threshold in space.thresholds[p.dim] for rule in policy for p in rule.predicates)


@pytest.mark.parametrize(
    "space",
    [
        SearchSpace(thresholds=SETS, n_actions=3, max_rules=4, max_predicates=3),
        SearchSpace(thresholds=SETS, n_actions=2, n_rules=3, max_predicates=2),
        SearchSpace(thresholds=SETS, n_actions=2, max_rules=1, max_predicates=1),
    ],
    ids=["max4", "exact3", "max1"],
)
def test_operators_keep_invariants(space):
    rng = random.Random(0)
    population = [random_policy(rng, space) for _ in range(30)]
    for _ in range(3000):
        a, b = rng.sample(population, 2)
        if rng.random() < 0.5:
            c1, c2 = crossover(copy.deepcopy(a), copy.deepcopy(b), rng, space)
            children = [c1, c2]
        else:
            children = list(mutate(copy.deepcopy(a), rng, space))
        for child in children:
            assert space.admits(child), child
            assert fits_sets(child, space)
            assert not child.fitness.valid
        population[rng.randrange(len(population))] = children[0]
    if space.n_rules is not None:
        assert {len(p) for p in population} == {space.n_rules}
    else:
        assert max(len(p) for p in population) <= space.max_rules


def test_every_mutation_kind_is_reachable_and_changes_the_policy():
    space = SearchSpace(thresholds=SETS, n_actions=3, max_rules=4, max_predicates=3)
    rng = random.Random(3)
    for kind in MUTATIONS:
        changed = 0
        for _ in range(50):
            p = random_policy(rng, space, n_rules=2)
            before = copy.deepcopy(p)
            mutate(p, rng, space, weights={kind: 1.0})
            changed += p != before
            assert space.admits(p)
        assert changed > 25, kind


def test_rule_bounds_are_respected():
    space = SearchSpace(thresholds=SETS, n_actions=2, max_rules=2)
    rng = random.Random(1)
    p = random_policy(rng, space, n_rules=2)
    mutate(p, rng, space, weights={"add_rule": 1.0})
    assert len(p) == 2  # at the maximum: nothing to add
    one = random_policy(rng, space, n_rules=1)
    mutate(one, rng, space, weights={"remove_rule": 1.0})
    assert len(one) == 1  # never below one rule
    exact = SearchSpace(thresholds=SETS, n_actions=2, n_rules=2)
    q = random_policy(rng, exact)
    before = copy.deepcopy(q)
    mutate(q, rng, exact, weights={"add_rule": 1.0})
    assert len(q) == 2 and q != before  # exact count: a rule is replaced


def test_neighbour_threshold_moves_one_step():
    values = (-1.0, 0.0, 1.0, 2.0)
    rng = random.Random(0)
    assert {neighbour_threshold(rng, values, 0.0) for _ in range(50)} == {-1.0, 1.0}
    assert {neighbour_threshold(rng, values, -1.0) for _ in range(20)} == {0.0}
    assert {neighbour_threshold(rng, values, 0.3) for _ in range(50)} == {0.0, 1.0}


def test_crossover_is_one_point_rule_segments():
    space = SearchSpace(thresholds=SETS, n_actions=2, n_rules=4)
    rng = random.Random(5)
    a, b = random_policy(rng, space), random_policy(rng, space)
    for _ in range(20):
        c1, c2 = crossover(copy.deepcopy(a), copy.deepcopy(b), rng, space)
        cut = next((i for i in range(4) if c1[i] != a[i]), 4)
        assert list(c1) == list(a)[:cut] + list(b)[cut:]
        assert list(c2) == list(b)[:cut] + list(a)[cut:]


def test_operators_are_deterministic_for_a_seed():
    space = SearchSpace(thresholds=SETS, n_actions=3, max_rules=4)

    def run(seed):
        rng = random.Random(seed)
        p = random_policy(rng, space)
        for _ in range(100):
            (p,) = mutate(p, rng, space)
        return bg.unparse(p)

    assert run(7) == run(7)
    assert run(7) != run(8)


def test_search_space_rejects_bad_settings():
    with pytest.raises(ValueError, match="n_rules"):
        SearchSpace(thresholds=SETS, n_actions=2, n_rules=0)
    with pytest.raises(ValueError, match="threshold"):
        SearchSpace(thresholds=((),), n_actions=2)


def test_a_clone_shares_its_immutable_rules_but_not_its_fitness():
    import pickle

    p = bg.parse("if s[0] > 0.3 and s[1] < 0.1 then 2 elif s[1] > 0 then 2 else 0")
    p.fitness.values, p.mean_return, p.behaviour = (1.0,), 3.0, np.zeros(2)
    q = copy.deepcopy(p)
    assert q == p and q[0] is p[0] and q.fallback == p.fallback
    q.fitness.values = (2.0,)
    q.behaviour[0] = 5.0
    assert p.fitness.values == (1.0,) and p.behaviour[0] == 0.0
    r = pickle.loads(pickle.dumps(p))
    assert r == p and r.fitness.values == (1.0,) and r.mean_return == 3.0
