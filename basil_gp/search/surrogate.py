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

from collections.abc import Sequence

import numpy as np

from ..engine import BranchValues
from ..language.policy import OPS, Policy, Predicate, Rule
from .blas import one_blas_thread
from .edits import _fires, _holds


class Surrogate:
    """The estimated gain in return of any policy over ``π``, on the states of one set of
    branch values of ``π``.

    ``gain(π') = mean over episodes of Σ weight · (Q[s, π'(s)] − V(s))`` over the
    recorded states ``s`` where ``π'`` acts otherwise than ``π``, ``V(s)`` the value
    of ``π``'s own action there, which the engine records as ``π`` followed
    (``BranchValues.follow``); ``fitness`` subtracts λ · predicates. With actions held
    ``h`` steps (``BranchValues.hold``), each advantage is divided by ``h``: it measures
    ``h`` changed decisions. The baseline is ``π`` followed, not ``π``'s own action
    held: a policy that pulses an engine for a step or two would otherwise look worse
    than any alternative held as long.

    Args:
        data: branch values of ``policy``.
        policy: ``π``, the policy the states were visited by.
        lam: λ, the penalty per predicate.
    """

    def __init__(self, data: BranchValues, policy: Policy, lam: float,
                 max_change: float | None = None):
        self.obs = np.asarray(data.obs, dtype=np.float64)  # compared as Policy.act compares
        self.q = np.asarray(data.returns, dtype=np.float64)
        self.lam = float(lam)
        self.n_episodes = max(int(data.episodes), 1)
        self.weight = data.weights() / max(int(data.hold), 1)
        self._rows = np.arange(len(self.obs))
        self._masks: dict[Predicate, np.ndarray] = {}
        self._rule_masks: dict[Rule, np.ndarray] = {}
        self.own = self.actions(policy)
        self._own_q = self.q[self._rows, self.own]
        self.max_change = max_change

    def actions(self, policy: Policy) -> np.ndarray:
        """``[N]`` the action ``policy`` takes at each recorded state."""
        out = np.full(len(self.obs), policy.fallback, dtype=np.int64)
        for rule in reversed(policy):  # an earlier rule overwrites a later one: first wins
            out[self._holds_all(rule)] = rule.action
        return out

    def gain(self, policy: Policy, actions: np.ndarray | None = None) -> float:
        """The estimated gain in mean return of ``policy`` over ``π`` (``actions``:
        ``self.actions(policy)``, where the caller has it already)."""
        acts = self.actions(policy) if actions is None else actions
        gain = (self.q[self._rows, acts] - self._own_q) * self.weight
        return float(gain.sum()) / self.n_episodes

    def fitness(self, policy: Policy, actions: np.ndarray | None = None) -> float:
        """The estimated gain less λ · predicates; ``-inf`` for a policy that acts
        otherwise than ``π`` on more than ``max_change`` of the states (a first-order
        estimate holds only for small changes); ``actions`` as for :meth:`gain`."""
        acts = self.actions(policy) if actions is None else actions
        if self.max_change is not None and self.changed(policy, acts) > self.max_change:
            return -np.inf
        return self.gain(policy, acts) - self.lam * policy.complexity

    def changed(self, policy: Policy, actions: np.ndarray | None = None) -> float:
        """The share of the recorded states where ``policy`` acts otherwise than ``π``;
        ``actions`` as for :meth:`gain`."""
        acts = self.actions(policy) if actions is None else actions
        # a count over the length: the mean of the booleans, bit for bit, without NumPy's
        # float summation
        return np.count_nonzero(acts != self.own) / len(self.own) if len(self.own) else 0.0

    def scored(self, policy: Policy) -> tuple[float, bytes]:
        """``(fitness, key)``: :meth:`fitness`, and the actions on the recorded states
        as bytes (equal for policies that act alike on every one); the actions are
        computed once for both."""
        acts = self.actions(policy)
        return self.fitness(policy, acts), acts.tobytes()

    def _mask(self, pred: Predicate) -> np.ndarray:
        mask = self._masks.get(pred)
        if mask is None:
            mask = self._masks[pred] = _holds(pred, self.obs)
        return mask

    def _holds_all(self, rule: Rule) -> np.ndarray:
        """Where every predicate of ``rule`` holds (kept: a search's candidates share
        most of their rules)."""
        mask = self._rule_masks.get(rule)
        if mask is None:
            masks = [self._mask(pred) for pred in rule.predicates]
            mask = np.logical_and.reduce(masks) if masks else np.ones(len(self.obs), bool)
            self._rule_masks[rule] = mask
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
        does on every recorded state, none outside the surrogate's trust radius.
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
            f, key = surrogate.scored(p)
            best = scored.get(key)
            if best is None or f > best[0]:
                scored[key] = (f, p)
            ranked.append((f, p))
        ranked.sort(key=lambda item: item[0], reverse=True)
        return ranked

    ranked = score(pool)
    for _ in range(generations):
        parents = [p for _, p in ranked[:elites]]
        children: list[Policy] = []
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
        (item for key, item in scored.items() if key != own and item[0] > -np.inf),
        key=lambda item: -item[0],
    )
    return [p for _, p in best[:k]]


@one_blas_thread
def insertions(
    policy: Policy,
    surrogate: Surrogate,
    space,
    *,
    trust: Sequence[float] = (1.0,),
    k: int = 8,
    distinct: bool = False,
) -> list[Policy]:
    """The ``k`` best policies, by ``surrogate``'s fitness, made by inserting one rule
    into ``policy``, for each trust radius in ``trust``.

    The search is exhaustive over where the rule goes, its action and its condition
    (one predicate, or two where ``space`` allows it, with the space's thresholds): a
    rule inserted at position ``i`` changes the action only at the states no earlier
    rule decides and its condition holds, so every candidate's gain is a sum of
    advantages over a mask, and all conditions of a position and action are scored
    by one matrix product. The random operators of :func:`surrogate_search` rarely
    draw the one rule of thousands that brakes near the ground; this finds it.

    Args:
        distinct: keep only the best rule of each shape (position, action and the
            variables its condition reads) within a radius: the surrogate's best few
            are otherwise the same rule with neighbouring thresholds, and the rule that
            really gains is often further down (a first-order estimate misjudges how
            far a new rule moves the states visited).

    Returns:
        Up to ``k`` policies per radius that gain by the surrogate (best first), none
        acting alike on every recorded state, none with more rules than ``space``
        allows.
    """
    if len(policy) >= space.max_rules:
        return []
    obs, q, own = surrogate.obs, surrogate.q, surrogate.own
    n, n_actions = q.shape
    if n == 0:
        return []
    preds, masks = _predicate_masks(space, obs)
    if not preds:
        return []
    m = masks.astype(np.float64)
    adv = (q - surrogate._own_q[:, None]) * (surrogate.weight / surrogate.n_episodes)[:, None]
    pairs = space.max_predicates >= 2
    upper = np.triu(np.ones((len(preds), len(preds)), dtype=bool), 1) if pairs else None
    dims = np.array([p.dim for p in preds])
    blocks = [(np.flatnonzero(dims == a), np.flatnonzero(dims == b))
              for a in np.unique(dims) for b in np.unique(dims) if a <= b]
    open_ = ~np.zeros(n, dtype=bool)  # states no rule before the insertion point decides
    found: list[tuple[float, float, int, tuple[Predicate, ...], int]] = []
    for position in range(len(policy) + 1):
        for action in range(n_actions):
            changes = (open_ & (own != action)).astype(np.float64)
            value = adv[:, action] * open_
            gain1, share1 = m @ value - surrogate.lam, (m @ changes) / n
            for i in np.flatnonzero(gain1 > 0):
                found.append((gain1[i], share1[i], position, (preds[i],), action))
            if pairs:
                gain2 = (m * value) @ m.T - 2 * surrogate.lam
                share2 = ((m * changes) @ m.T) / n
                for radius in trust:  # the best pairs within each radius
                    keep = upper & (gain2 > 0) & (share2 <= radius)
                    scores = np.where(keep, gain2, -np.inf)
                    picks = (_best_per_block(scores, blocks) if distinct else
                             zip(*np.unravel_index(np.argsort(-scores, axis=None)[: 2 * k],
                                                   scores.shape)))
                    for a, b in picks:
                        if keep[a, b]:
                            found.append((gain2[a, b], share2[a, b], position,
                                          (preds[a], preds[b]), action))
        if position < len(policy):
            open_ = open_ & ~_fires(policy[position], obs)
    found.sort(key=lambda item: -item[0])
    out, seen = [], {surrogate.own.tobytes()}
    for radius in trust:
        taken, shapes = 0, set()
        for _, share, position, condition, action in found:
            shape = (position, action, tuple(sorted(p.dim for p in condition)))
            if share > radius or (distinct and shape in shapes):
                continue
            rules = list(policy)
            rules.insert(position, Rule(condition, action))
            candidate = Policy(rules, policy.fallback)
            key = surrogate.actions(candidate).tobytes()
            if key in seen:
                continue
            seen.add(key)
            shapes.add(shape)
            out.append(candidate)
            taken += 1
            if taken == k:
                break
    return out


def _best_per_block(scores: np.ndarray, blocks) -> list[tuple[int, int]]:
    """The best cell of each block ``(rows, columns)`` of ``scores`` (a pair of
    variables' predicates)."""
    out = []
    for rows, cols in blocks:
        block = scores[np.ix_(rows, cols)]
        if block.size:
            a, b = np.unravel_index(int(np.argmax(block)), block.shape)
            out.append((int(rows[a]), int(cols[b])))
    return out


def _predicate_masks(space, obs: np.ndarray) -> tuple[list[Predicate], np.ndarray]:
    """Every predicate ``space`` can build that splits the recorded states, and its
    mask over them."""
    preds, masks = [], []
    for dim, values in enumerate(space.thresholds):
        for threshold in values:
            for op in OPS:
                pred = Predicate(dim, op, float(threshold))
                mask = _holds(pred, obs)
                if mask.any() and not mask.all():
                    preds.append(pred)
                    masks.append(mask)
    return preds, np.array(masks).reshape(len(masks), len(obs))


def split(data: BranchValues, part: int, parts: int = 2) -> BranchValues:
    """The points of every ``parts``-th episode of ``data``, from episode ``part`` on.

    Example:
        >>> from basil_gp import parse
        >>> from basil_gp.engine import branch_values
        >>> data = branch_values(parse("if s[2] > 0 then 1 else 0"), "CartPole-v1", range(4))
        >>> half = split(data, 1)
        >>> half.episodes, sorted(set(half.episode.tolist()))
        (2, [1, 3])
    """
    keep = np.asarray(data.episode) % parts == part
    return BranchValues(
        obs=np.asarray(data.obs)[keep],
        returns=np.asarray(data.returns)[keep],
        episode=np.asarray(data.episode)[keep],
        step=np.asarray(data.step)[keep],
        episodes=len(range(part, data.episodes, parts)),
        stride=data.stride,
        weight=data.weights()[keep],
        exact=data.exact,
        hold=data.hold,
        follow=None if data.follow is None else np.asarray(data.follow)[keep],
    )


TRUST = (0.02, 0.05, 0.1)  # shares of the recorded states a proposal may act otherwise on
# ...for one-rule insertions, wider: on LunarLander-v3 the rule that turns a hovering
# policy into one that lands half its episodes (bench/lunarlander_components.py, B2 on
# B1+A: -5.55 to 100.67) acts otherwise on 14 % of the recorded states
INSERT_TRUST = (0.05, 0.1, 0.2, 0.3, 0.5)
# Episodes the proposals still in a round's race have run, stage by stage (a quarter go
# on each time): the surrogate ranks the rule that really gains 7th of forty on
# LunarLander-v3 (bench/lunarlander_proposals.py), so many proposals get a few real
# episodes each rather than a few proposals many
ITERATE_RACE = (10, 40, 100)
# ...and, where no finalist is significantly better at the last stage, those still ahead
# run on to these many episodes: a gain of +7 with a paired standard deviation of 110 an
# episode (LunarLander-v3) clears 1.5 standard errors only after about 550 of them; after
# 1,500 a gain of +4.3 does. LunarLander-v3 from scratch, seeds 0-4: median 169.51 and worst
# 162.00 with the stage of 1,500, against 166.96 and 139.82 without it
# (bench/results/NOTES.md)
ITERATE_EXTEND = (250, 600, 1500)


def iterate(
    policy: Policy,
    toolbox,
    *,
    key: int = 0,
    episodes: int = 16,
    trust: Sequence[float] = TRUST,
    insert_trust: Sequence[float] = INSERT_TRUST,
    proposals: int = 32,
    race: Sequence[int] = ITERATE_RACE,
    extend: Sequence[int] = ITERATE_EXTEND,
    significance: float = 1.5,
):
    """One round of rollout-based policy iteration from ``policy``, with the rule list
    as the learner.

    Record :func:`~basil_gp.engine.branch_values` on ``episodes`` fresh episodes (the
    toolbox's ``branch_points``, ``branch_hold`` and ``branch_horizon``); run
    :func:`surrogate_search` once for each trust radius in ``trust`` (the most a
    proposal may change of the recorded decisions: a first-order estimate holds only
    near ``policy``), :func:`insertions` of distinct shapes with the radii
    ``insert_trust`` and, where the rule list is full, the advantage-guided edits of
    :func:`~basil_gp.search.edits.propose` (a rule replaced, removed or split, the
    fallback changed); race the ``proposals`` best by the surrogate, an equal share of
    them from each source, against ``policy`` on fresh episodes, paired: all run
    ``race[0]`` episodes, the best quarter go on to ``race[1]``, and so on; where no
    finalist is significantly better then, those still ahead run on to each of
    ``extend`` in turn. The finalist with the best lower bound replaces ``policy`` only
    if its paired gain in fitness, less ``significance`` standard errors, is above
    zero. Episodes come from :func:`~basil_gp.search.evaluator.improve_seeds` and
    :func:`~basil_gp.search.evaluator.extension_seeds` (below 500,000).

    Returns:
        ``(policy, record)``: the better policy (its fitness from the race) or
        ``policy`` itself, and ``dict(move="iterate", predicted, gain, accepted)``.
    """
    from ..engine import branch_values
    from .edits import _race, _set_fitness, branch_settings
    from .evaluator import extension_seeds, improve_seeds

    branch, check = improve_seeds(toolbox.seed, 0, episodes, race[-1], key=key)
    if extend and extend[-1] > race[-1]:
        more = extension_seeds(toolbox.seed, key, extend[-1] - race[-1],
                               exclude=np.concatenate([branch, check]))
        check = np.concatenate([check, more])
    data = branch_values(policy, toolbox.spec, branch, map=toolbox.map,
                         **branch_settings(toolbox))
    surrogate, pool = round_proposals(policy, data, toolbox, trust=trust,
                                      insert_trust=insert_trust, k=proposals)
    record = dict(move="iterate", predicted=surrogate.fitness(pool[0]) if pool else 0.0,
                  gain=0.0, accepted=False)
    if not pool:
        return policy, record
    pick, bound, returns = _race([policy, *pool], check, toolbox, significance, stages=race,
                                 extend=extend)
    record["gain"] = bound
    if not pick:
        return policy, record
    better = pool[pick - 1]
    _set_fitness(better, returns, toolbox.evaluator)
    record["accepted"] = True
    record["predicted"] = surrogate.fitness(better)
    return better, record


def round_proposals(
    policy: Policy,
    data: BranchValues,
    toolbox,
    *,
    trust: Sequence[float] = TRUST,
    insert_trust: Sequence[float] = INSERT_TRUST,
    k: int = 32,
) -> tuple[Surrogate, list[Policy]]:
    """The surrogate of ``data`` and the ``k`` proposals a round of :func:`iterate`
    races: the best by it of :func:`surrogate_search` at each radius of ``trust``, of
    :func:`insertions` of distinct shapes with the radii ``insert_trust`` and, where the
    rule list is full, of the edits of :func:`~basil_gp.search.edits.propose`, an equal
    share from each source (:func:`_shortlist`)."""
    from .edits import propose

    lam = toolbox.evaluator.lam
    surrogate = Surrogate(data, policy, lam)
    searched = [p for radius in trust
                for p in surrogate_search(policy, Surrogate(data, policy, lam, radius), toolbox)]
    inserted = insertions(policy, surrogate, toolbox.space, trust=insert_trust, k=k,
                          distinct=True)
    sources = [searched, inserted]
    if len(policy) >= toolbox.space.max_rules:  # no room for an insertion: edit a rule
        sources.append([e.policy for e in propose(policy, data, toolbox.space, lam, k=k)])
    return surrogate, _shortlist(surrogate, sources, k)


def _shortlist(surrogate: Surrogate, sources: list[list[Policy]], k: int) -> list[Policy]:
    """The ``k`` policies of ``sources`` that gain most by ``surrogate``: the best
    ``k // len(sources)`` of each source, then the best of the rest; policies acting
    alike on every recorded state count once, and none that does not gain."""
    share = k // max(len(sources), 1)
    chosen: dict[bytes, tuple[float, Policy]] = {}
    rest: list[tuple[float, bytes, Policy]] = []
    for source in sources:
        scored = sorted(((*surrogate.scored(p), p) for p in source), key=lambda item: -item[0])
        taken = 0
        for fitness, key, p in scored:
            if fitness <= 0 or key in chosen:
                continue
            if taken < share:
                chosen[key], taken = (fitness, p), taken + 1
            else:
                rest.append((fitness, key, p))
    for fitness, key, p in sorted(rest, key=lambda item: -item[0]):
        if len(chosen) >= k:
            break
        chosen.setdefault(key, (fitness, p))
    return [p for _, p in sorted(chosen.values(), key=lambda item: -item[0])]
