"""A surrogate fitness from action values, and a genetic search on it.

:func:`~basil_gp.engine.branch_values` records, at states a policy ``π`` visits, the
return each action would have led to. By the performance-difference lemma, a policy
``π'`` that acts differently on those states gains, to first order, the sum of the
advantages of its actions there: its return is estimated without a single env step,
as array operations over the recorded states. :class:`Surrogate` computes that estimate
(less λ · predicates) for any rule list; :func:`surrogate_search` runs BASIL's own
operators (the toolbox's ``mutate`` and ``mate``) on it for many generations in a
fraction of a second, and returns the best distinct policies it found, to be checked
on real episodes (rollout-based policy iteration with the rule list as the learner).

Example:
    >>> from basil_gp import make_toolbox, parse
    >>> from basil_gp.engine import branch_values
    >>> tb = make_toolbox("CartPole-v1", seed=0)
    >>> p = parse("if s[2] > 0 then 1 else 0")
    >>> s = Surrogate(branch_values(p, "CartPole-v1", range(5)), p, lam=1.0)
    >>> s.gain(p), s.fitness(p)
    (0.0, -1.0)
    >>> better = surrogate_search(p, s, tb, generations=10, population=50)[0]
    >>> s.gain(better) > 50
    True
"""

from __future__ import annotations

import numpy as np

from .engine import BranchValues
from .policy import Policy, Predicate


class Surrogate:
    """The estimated gain in return of any policy over ``π``, on the states of one set of
    branch values of ``π``.

    ``gain(π') = mean over episodes of Σ weight · (Q[s, π'(s)] − Q[s, π(s)])`` over the
    recorded states ``s``; ``fitness`` subtracts λ · predicates. With actions held ``h``
    steps (``BranchValues.hold``), each advantage is divided by ``h``: it measures ``h``
    changed decisions.

    Args:
        data: branch values of ``policy``.
        policy: ``π``, the policy the states were visited by.
        lam: λ, the penalty per predicate.
    """

    def __init__(self, data: BranchValues, policy: Policy, lam: float):
        self.obs = np.asarray(data.obs, dtype=np.float64)  # compared as Policy.act compares
        self.q = np.asarray(data.returns, dtype=np.float64)
        self.lam = float(lam)
        self.n_episodes = max(int(data.episodes), 1)
        self.weight = data.weights() / max(int(data.hold), 1)
        self._rows = np.arange(len(self.obs))
        self._masks: dict[Predicate, np.ndarray] = {}
        self.own = self.actions(policy)
        self._own_q = self.q[self._rows, self.own]

    def actions(self, policy: Policy) -> np.ndarray:
        """``[N]`` the action ``policy`` takes at each recorded state."""
        out = np.full(len(self.obs), policy.fallback, dtype=np.int64)
        decided = np.zeros(len(self.obs), dtype=bool)
        for rule in policy:
            fires = ~decided
            for pred in rule.predicates:
                fires &= self._mask(pred)
            out[fires] = rule.action
            decided |= fires
        return out

    def gain(self, policy: Policy) -> float:
        """The estimated gain in mean return of ``policy`` over ``π``."""
        gain = (self.q[self._rows, self.actions(policy)] - self._own_q) * self.weight
        return float(gain.sum()) / self.n_episodes

    def fitness(self, policy: Policy) -> float:
        """The estimated gain less λ · predicates."""
        return self.gain(policy) - self.lam * policy.complexity

    def _mask(self, pred: Predicate) -> np.ndarray:
        mask = self._masks.get(pred)
        if mask is None:
            column = self.obs[:, pred.dim]
            mask = column > pred.threshold if pred.op == ">" else column < pred.threshold
            self._masks[pred] = mask
        return mask


def surrogate_search(
    policy: Policy,
    surrogate: Surrogate,
    toolbox,
    *,
    starts: list[Policy] | None = None,
    population: int = 200,
    generations: int = 40,
    elites: int = 20,
    k: int = 8,
) -> list[Policy]:
    """The ``k`` best distinct policies a genetic search on ``surrogate`` finds.

    The population starts from ``policy``, ``starts`` (archive elites, say) and their
    mutants; each generation keeps the ``elites`` fittest by the surrogate and fills up
    with children made by ``toolbox.mate`` and ``toolbox.mutate`` (so the search space,
    rule budget and random stream are the toolbox's). Policies that act alike on every
    recorded state count once, the one with fewer predicates first.

    Returns:
        Up to ``k`` policies, best surrogate fitness first, none acting as ``policy``
        does on every recorded state.
    """
    rng = toolbox.rng
    pool = [Policy(list(p), p.fallback) for p in [policy, *(starts or [])]]
    while len(pool) < population:
        (child,) = toolbox.mutate(toolbox.clone(rng.choice(pool[: 1 + len(starts or [])])))
        pool.append(child)
    scored: dict[bytes, tuple[float, Policy]] = {}

    def score(candidates):
        ranked = []
        for p in candidates:
            key = surrogate.actions(p).tobytes()
            f = surrogate.fitness(p)
            best = scored.get(key)
            if best is None or f > best[0]:
                scored[key] = (f, p)
            ranked.append((f, p))
        ranked.sort(key=lambda item: item[0], reverse=True)
        return ranked

    ranked = score(pool)
    for _ in range(generations):
        parents = [p for _, p in ranked[:elites]]
        children = []
        while len(children) < population - len(parents):
            a, b = rng.choice(parents), rng.choice(parents)
            if rng.random() < 0.5:
                child, _ = toolbox.mate(toolbox.clone(a), toolbox.clone(b))
            else:
                child = toolbox.clone(a)
            (child,) = toolbox.mutate(child)
            children.append(child)
        ranked = score(children) + ranked[:elites]
        ranked.sort(key=lambda item: item[0], reverse=True)
    own = surrogate.actions(policy).tobytes()
    best = sorted(
        (item for key, item in scored.items() if key != own), key=lambda item: -item[0]
    )
    return [p for _, p in best[:k]]
