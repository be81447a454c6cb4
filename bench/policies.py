"""Policies the benchmarks run: random rule lists and hand-written ones, per task."""

from __future__ import annotations

import numpy as np

from basil_gp.base.tasks import get_task, threshold_sets
from basil_gp.language.policy import Policy, Predicate, Rule


def random_policy(task: str, rng: np.random.Generator, *, max_rules=5, max_preds=3) -> Policy:
    """1..max_rules rules of 1..max_preds predicates; thresholds from the task's sets."""
    spec = get_task(task)
    sets = threshold_sets(task)
    rules = []
    for _ in range(rng.integers(1, max_rules + 1)):
        preds = []
        for _ in range(rng.integers(1, max_preds + 1)):
            dim = int(rng.integers(spec.obs_dim))
            preds.append(Predicate(dim, "<>"[rng.integers(2)], float(rng.choice(sets[dim]))))
        rules.append(Rule(tuple(preds), int(rng.integers(spec.n_actions))))
    return Policy(rules, fallback=int(rng.integers(spec.n_actions)))


def random_policies(task: str, n: int, seed: int = 0) -> list[Policy]:
    """``n`` random policies (see :func:`random_policy`), reproducible from ``seed``."""
    rng = np.random.default_rng(seed)
    return [random_policy(task, rng) for _ in range(n)]


def _p(rules, fallback) -> Policy:
    return Policy([Rule(tuple(Predicate(*p) for p in preds), a) for preds, a in rules], fallback)


HAND_WRITTEN = {
    "CartPole-v1": [
        _p([([(2, ">", -0.02), (3, ">", -0.3)], 1)], 0),
        _p([([(3, ">", 0.0)], 1)], 0),
        _p([([(2, ">", 0.0)], 1)], 0),
        _p([([(2, "<", -0.05)], 0), ([(3, ">", 0.1)], 1), ([(0, "<", -1.0)], 1)], 0),
    ],
    "MountainCar-v0": [
        _p([([(1, ">", 0.0)], 2)], 0),
        _p([([(1, ">", 0.0)], 2), ([(0, ">", 0.3), (0, "<", 0.6), (1, ">", -0.07)], 0)], 0),
        _p([([(1, "<", 0.0)], 0)], 2),
        _p([([(0, "<", -0.9)], 2), ([(1, ">", 0.001)], 2)], 1),
    ],
    "Acrobot-v1": [
        _p([([(5, ">", 0.0)], 2)], 0),
        _p([([(4, ">", 0.0)], 2), ([(4, "<", 0.0)], 0)], 1),
        _p([([(1, ">", 0.0), (5, ">", 0.0)], 2), ([(5, "<", 0.0)], 0)], 1),
        _p([([(4, ">", 0.0)], 0)], 2),
    ],
}


def evolved_like(task: str, n: int, seed: int = 0) -> list[Policy]:
    """``n`` variants of the hand-written policies, as a population after some search has.

    Each variant takes a hand-written policy, moves every threshold by up to two steps of
    the task's threshold set, and inserts 0-3 random rules at random places.
    """
    rng = np.random.default_rng(seed)
    sets = threshold_sets(task)
    out = []
    for _ in range(n):
        base = HAND_WRITTEN[task][rng.integers(len(HAND_WRITTEN[task]))]
        rules = []
        for rule in base:
            preds = []
            for p in rule.predicates:
                grid = np.asarray(sets[p.dim])
                i = int(np.abs(grid - p.threshold).argmin() + rng.integers(-2, 3))
                preds.append(Predicate(p.dim, p.op, float(grid[np.clip(i, 0, len(grid) - 1)])))
            rules.append(Rule(tuple(preds), rule.action))
        for _ in range(rng.integers(0, 4)):
            extra = random_policy(task, rng, max_rules=1)[0]
            rules.insert(int(rng.integers(len(rules) + 1)), extra)
        out.append(Policy(rules, fallback=base.fallback))
    return out
