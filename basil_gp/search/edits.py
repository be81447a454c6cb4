"""Advantage-guided improvement of one policy: its best edits, scored from the return of
every action at the states it visits, then checked on fresh episodes.

The classic-control tasks are deterministic once reset, so at each state a policy visits
:func:`~basil_gp.engine.branch_values` gives the exact return every action would have
led to, the policy followed afterwards. An edit of the policy changes its action only
where its decision changes, so its gain is, to first order (the performance-difference
lemma on the old policy's states), the sum of the advantages of the new actions over
those states. That scores every edit of a kind at once, as a few array products:

- **replace** rule *i* by any rule of one or two predicates from the threshold sets
  (a changed threshold, operator, variable or action, a narrowed or widened rule);
- **insert** such a rule at any position; **remove** a rule;
- **split** rule *i* into two narrowed copies with its action (``R and p1``,
  ``R and p2``), a move random mutation seldom makes;
- change the **fallback** action.

Each is ranked by its predicted gain in fitness less a standard error over episodes. The
best race the policy itself on fresh episodes, paired episode by episode, and one
replaces it only if its gain there is clearly above zero (:func:`improve`).

Example:
    >>> import basil_gp as bg
    >>> tb = bg.make_toolbox("CartPole-v1", seed=0)
    >>> start = bg.parse("if s[2] > 0 then 1 else 0")
    >>> better, log = bg.improve(start, tb, rounds=1)
    >>> log[0]["accepted"], log[0]["move"], better.mean_return > 2 * 42
    (True, 'replace', True)
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..engine import BranchValues, branch_values
from ..language.policy import Policy, Predicate, Rule
from .blas import one_blas_thread
from .evaluator import improve_seeds
from .operators import SearchSpace

BRANCH_EPISODES = 100
RACE = (100, 400, 1500)  # episodes run by the proposals still in the race, stage by stage
HALVING = 4  # each stage keeps a quarter of the proposals
PROPOSALS = 64
PER_MOVE = 8  # the fewest proposals drawn from each move (rule, action) before the cut
CAUTION = 1.0
SIGNIFICANCE = 1.5
LEADS = 24  # best single conditions a pair of predicates starts from
SHORTLIST = 4  # pairs re-ranked by their standard error, per proposal wanted
PATIENCE = 4


@dataclass(frozen=True)
class Proposal:
    """An edited policy and its predicted gain in fitness (return − λ · predicates)."""

    policy: Policy
    gain: float
    move: str


@one_blas_thread
def propose(
    policy: Policy,
    data: BranchValues,
    space: SearchSpace,
    lam: float,
    k: int = PROPOSALS,
    *,
    z: float = CAUTION,
) -> list[Proposal]:
    """The ``k`` edits of ``policy`` with the highest predicted gain (only gains > 0).

    Args:
        policy: the policy ``data`` was recorded with.
        data: :func:`~basil_gp.engine.branch_values` of ``policy``.
        space: what the edits may build (rule and predicate limits, threshold sets).
        lam: λ, the fitness penalty per predicate.
        k: how many proposals.
        z: how many standard errors (over episodes) a predicted gain is marked down by.

    Example:
        >>> from basil_gp import make_toolbox, parse
        >>> tb = make_toolbox("CartPole-v1")
        >>> p = parse("if s[2] > 0 then 1 else 0")
        >>> data = branch_values(p, "CartPole-v1", range(20))
        >>> best = propose(p, data, tb.space, lam=1.0)[0]
        >>> best.gain > 50, best.move
        (True, 'replace')
    """
    scorer = _Scorer(policy, data, space, lam, z)
    found: dict[str, Proposal] = {}
    for proposal in scorer.proposals(max(PER_MOVE, k // 4)):
        key = proposal.policy.key()
        if proposal.gain > 0 and space.admits(proposal.policy):
            if key not in found or found[key].gain < proposal.gain:
                found[key] = proposal
    return sorted(found.values(), key=lambda p: -p.gain)[:k]


class _Scorer:
    """Predicted gains of every edit of one policy on one set of branch values.

    A gain is a mean over episodes of the edit's summed advantages in each; proposals
    are ranked by that mean less ``z`` standard errors, so that a gain resting on a few
    lucky episodes (or one of the many thousand edits that noise favours) ranks low.
    """

    def __init__(self, policy: Policy, data: BranchValues, space: SearchSpace, lam: float,
                 z: float):
        self.policy, self.space, self.lam, self.z = policy, space, lam, z
        obs = np.asarray(data.obs, dtype=np.float64)  # compared as Policy.act compares
        n = len(obs)
        self.n_episodes = max(data.episodes, 1)
        self.episode = np.asarray(data.episode)
        universe = [
            Predicate(d, op, t)
            for d in range(space.obs_dim)
            for t in space.thresholds[d]
            for op in ("<", ">")
        ]
        masks = np.stack([_holds(p, obs) for p in universe])  # [U, N]
        # a predicate that holds on every recorded state, or on none, tells them apart
        # no better than no predicate (and a rule that never fires gains nothing)
        useful = masks.any(axis=1) & ~masks.all(axis=1)
        self.universe = [p for p, keep in zip(universe, useful) if keep]  # type: ignore[arg-type]
        masks = masks[useful]
        self.masks = masks.astype(np.float32)  # 1.0 where the predicate holds
        u_dim = np.array([p.dim for p in self.universe])
        u_op = np.array([p.op == ">" for p in self.universe])
        # a pair on one variable with one operator says no more than one of them
        self.same = (u_dim[:, None] == u_dim[None, :]) & (u_op[:, None] == u_op[None, :])
        fires = np.array([_fires(rule, obs) for rule in policy]).reshape(len(policy), n)
        self.actions = np.array([rule.action for rule in policy] + [policy.fallback])
        self.first = _first_firing(fires, 0)  # [N] the firing rule; len(policy): fallback
        self.after = [_first_firing(fires, i + 1) for i in range(len(policy))]
        q = np.asarray(data.returns, dtype=np.float64)
        # each point stands for the steps around it: sums estimate whole episodes'
        weight = data.weights()[:, None]
        self.adv = (q - q[np.arange(n), self.actions[self.first]][:, None]) * weight
        self._reach_cache: tuple = (None, None, None)

    # -- the moves -------------------------------------------------------------------
    def proposals(self, k: int):
        policy, space = self.policy, self.space
        n_rules = len(policy)
        free_count = space.n_rules is None
        for i in range(n_rules):
            yield from self._replace(i, k)
            if free_count and n_rules > space.min_rules:
                yield self._remove(i)
            if (
                free_count
                and n_rules < space.max_rules
                and len(policy[i].predicates) < space.max_predicates
            ):
                yield from self._split(i, k)
        if free_count and n_rules < space.max_rules:
            for j in range(n_rules + 1):
                yield from self._insert(j, k)
        yield from self._fallback()

    def _after(self, i: int, rows: np.ndarray) -> np.ndarray:
        """Advantage, on ``rows``, of what the rules after rule ``i`` decide."""
        g = self.actions[self.after[i][rows]]
        return self.adv[rows][np.arange(int(rows.sum())), g]

    def _reaching(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """The states that reach rule ``i`` (no earlier rule fires), and the predicate
        masks on them (computed once for the moves at ``i``)."""
        if self._reach_cache[0] != i:
            rows = self.first >= i
            self._reach_cache = (i, rows, self.masks[:, rows])
        return self._reach_cache[1], self._reach_cache[2]

    def _replace(self, i: int, k: int):
        rows, masks = self._reaching(i)
        fall = self._after(i, rows)
        fall_e = self._totals(rows, fall)  # per episode, the same for every new action
        old = len(self.policy[i].predicates)
        for action in range(self.space.n_actions):
            w = self.adv[rows, action] - fall
            for score, preds in self._conditions(masks, rows, w, fall_e, k):
                rules = [*self.policy[:i], Rule(preds, action), *self.policy[i + 1 :]]
                yield self._proposal(rules, score, len(preds) - old, "replace")

    def _insert(self, j: int, k: int):
        rows, masks = self._reaching(j)
        for action in range(self.space.n_actions):
            w = self.adv[rows, action]
            for score, preds in self._conditions(masks, rows, w, None, k):
                rules = [*self.policy[:j], Rule(preds, action), *self.policy[j:]]
                yield self._proposal(rules, score, len(preds), "insert")

    def _remove(self, i: int) -> Proposal:
        rows = self.first == i
        mean, se = self._mean_se(self._totals(rows, self._after(i, rows)))
        rules = [*self.policy[:i], *self.policy[i + 1 :]]
        return self._proposal(rules, mean - self.z * se, -len(self.policy[i].predicates),
                              "remove")

    def _split(self, i: int, k: int):
        """Rule i → (R and p1), (R and p2): its states where neither holds fall through."""
        rows = self.first == i
        if not rows.any():
            return
        rule = self.policy[i]
        for score, (a, b) in self._pairs(1.0 - self.masks[:, rows], rows, self._after(i, rows),
                                          None, k):
            pair = [Rule((*rule.predicates, a), rule.action),
                    Rule((*rule.predicates, b), rule.action)]
            rules = [*self.policy[:i], *pair, *self.policy[i + 1 :]]
            yield self._proposal(rules, score, len(rule.predicates) + 2, "split")

    def _fallback(self):
        rows = self.first == len(self.policy)
        for action in range(self.space.n_actions):
            if action != self.policy.fallback:
                mean, se = self._mean_se(self._totals(rows, self.adv[rows, action]))
                policy = Policy(list(self.policy), action)
                yield Proposal(policy, float(mean - self.z * se), "fallback")

    # -- per-episode totals ----------------------------------------------------------
    def _totals(self, rows: np.ndarray, w: np.ndarray) -> np.ndarray:
        """``[E]``: the sum of ``w`` over each episode's ``rows``."""
        return np.bincount(self.episode[rows], weights=w, minlength=self.n_episodes)

    def _mean_se(self, totals: np.ndarray):
        e = self.n_episodes
        return totals.mean(axis=-1), totals.std(axis=-1) / np.sqrt(e)

    def _conditions(self, masks, rows, w, base_e, k: int):
        """The ``k`` best conditions of one and of two predicates for a rule whose
        firing states (of ``rows``) gain ``w``, on top of ``base_e`` (a per-episode
        ``[E]`` or ``None``); each as ``(mean − z · se of the per-episode total,
        predicates)``."""
        if not rows.any():
            return []
        w32 = w.astype(np.float32)
        sums = masks @ w32  # each condition's summed gain over all episodes
        shortlist = _top(sums, SHORTLIST * k)  # by mean, then re-ranked
        per_episode = self._episode_sums(rows, masks[shortlist] * w32)
        if base_e is not None:
            per_episode = per_episode + base_e
        mean, se = self._mean_se(per_episode)
        score = mean - self.z * se
        found = [
            (float(score[t]), (self.universe[shortlist[t]],))
            for t in _top(score - self.lam, k)
        ]
        if self.space.max_predicates >= 2:
            found += list(self._pairs(masks, rows, w32, base_e, k, sums))
        return found

    def _pairs(self, masks, rows, w, base_e, k: int, sums=None):
        """The ``k`` best pairs ``(p1, p2)`` where both of ``masks`` hold, summing ``w``.

        ``p1`` is one of the ``LEADS`` best single conditions (by ``sums``, each single
        condition's total, where the caller has them), ``p2`` any; the best
        ``SHORTLIST · k`` pairs by mean are re-ranked by mean − z · se.
        """
        m, w = masks, w.astype(np.float32)
        leads = _top(m @ w if sums is None else sums, LEADS)
        mean = ((m[leads] * w) @ m.T) / self.n_episodes  # [L, U]
        mean[self.same[leads]] = -np.inf
        shortlist = _top(mean.ravel(), SHORTLIST * k)
        a, b = leads[shortlist // len(m)], shortlist % len(m)
        both = m[a] * m[b]  # [T, N_rows]
        per_episode = self._episode_sums(rows, both * w)
        if base_e is not None:
            per_episode = per_episode + base_e
        mean_e, se = self._mean_se(per_episode)
        score = mean_e - self.z * se
        for t in _top(score - 2 * self.lam, k):
            yield float(score[t]), (self.universe[a[t]], self.universe[b[t]])

    def _episode_sums(self, rows: np.ndarray, values: np.ndarray) -> np.ndarray:
        """``[T, E]``: each row of ``values`` (``[T, N_rows]``) summed per episode (the
        states are recorded episode after episode, so each episode is one run)."""
        edges = np.searchsorted(self.episode[rows], np.arange(self.n_episodes + 1))
        starts = edges[:-1]
        ran = edges[1:] > starts  # an episode none of whose states are in rows sums to 0
        sums = np.zeros((len(values), self.n_episodes))
        sums[:, ran] = np.add.reduceat(values, starts[ran], axis=1, dtype=np.float64)
        return sums

    def _proposal(self, rules, gain: float, added_predicates: int, move: str) -> Proposal:
        policy = Policy(rules, self.policy.fallback)
        return Proposal(policy, float(gain - self.lam * added_predicates), move)


def improve(
    policy: Policy,
    toolbox,
    rounds: int,
    *,
    episodes: int = BRANCH_EPISODES,
    proposals: int = PROPOSALS,
    patience: int = PATIENCE,
    z: float = CAUTION,
    significance: float = SIGNIFICANCE,
    key: int = 0,
):
    """Advantage-guided local search from ``policy``: at most ``rounds`` rounds.

    Each round records :func:`~basil_gp.engine.branch_values` on ``episodes`` fresh
    episodes, scores every edit (:func:`propose`), and races the best ``proposals``
    against the policy on fresh episodes, paired episode by episode: all run ``RACE[0]``
    episodes, the best quarter go on to ``RACE[1]``, and so on. A finalist replaces the
    policy only if its gain in fitness, less ``significance`` standard errors, is above
    zero; of those, the one with the highest such bound. The search stops after
    ``patience`` rounds in a row that keep the policy. Episodes come
    from :func:`~basil_gp.search.evaluator.improve_seeds`: below 500,000, so never validation
    or test episodes.

    Args:
        policy: where to start.
        toolbox: from :func:`basil_gp.make_toolbox` (task, search space, λ, seed, map).
        rounds: the most rounds.
        episodes: episodes whose states are branched on, per round.
        proposals: proposals checked per round.
        patience: rounds in a row without a better policy before the search stops.
        z: see :func:`propose`.
        significance: standard errors a checked gain must clear.
        key: which stream of episodes (calls with the same key and seed share theirs).

    Returns:
        ``(policy, log)``: the improved policy (its fitness from the check that kept it)
        and one record per round: ``round``, ``move`` and ``predicted`` gain of the kept
        proposal (else of the best predicted one), ``gain`` (the kept proposal's lower
        bound, mean − significance · se of its paired gain; 0 if none) and ``accepted``.

    Example:
        >>> from basil_gp import make_toolbox, parse
        >>> tb = make_toolbox("CartPole-v1", seed=0)
        >>> better, log = improve(parse("if s[2] > 0 then 1 else 0"), tb, rounds=2)
        >>> log[0]["accepted"], better.mean_return > 100
        (True, True)
    """
    evaluator, space, lam = toolbox.evaluator, toolbox.space, toolbox.evaluator.lam
    current = Policy(list(policy), policy.fallback)
    log: list[dict] = []
    stale = 0
    for round_ in range(rounds):
        branch, verify = improve_seeds(toolbox.seed, round_, episodes, RACE[-1], key=key)
        data = branch_values(
            current, toolbox.spec, branch, map=toolbox.map, **branch_settings(toolbox)
        )
        found = propose(current, data, space, lam, proposals, z=z)
        pool = [current, *(p.policy for p in found)]
        best, margin, returns = _race(pool, verify, toolbox, significance)
        top = found[best - 1] if best else (found[0] if found else None)
        log.append(
            dict(
                round=round_,
                move=top.move if top else None,
                predicted=top.gain if top else 0.0,
                gain=margin,
                accepted=best > 0,
            )
        )
        if best:
            current = pool[best]
            _set_fitness(current, returns, evaluator)
        stale = 0 if best else stale + 1
        if stale >= patience:
            break
    return current, log


def branch_settings(toolbox) -> dict:
    """The toolbox's branching settings, as :func:`~basil_gp.engine.branch_values`
    keywords (``branch_points``, ``branch_hold``, ``branch_horizon``; the kernels'
    defaults otherwise)."""
    cfg = getattr(toolbox, "config", {})
    settings = {"backend": cfg.get("backend", "auto")}
    if settings["backend"] != "gymnasium":
        settings["backend"] = "auto"
    if cfg.get("branch_points"):
        settings["max_points"] = cfg["branch_points"]
    if cfg.get("branch_hold", 1) != 1:
        settings["hold"] = cfg["branch_hold"]
    if cfg.get("branch_horizon"):
        settings["horizon"] = cfg["branch_horizon"]
    return settings


def _race(pool, seeds, toolbox, significance: float, stages=RACE, halving: int = HALVING,
          extend: Sequence[int] = ()):
    """Race ``pool[1:]`` against ``pool[0]`` on the same episodes: all run the first
    ``stages[0]`` of ``seeds``, the better ``1 / halving`` go on to ``stages[1]``, and
    so on. Where no finalist is significantly better after the last stage, the
    finalists whose paired gain is still above 0 run on to each of ``extend`` (more
    of ``seeds``) in turn, until one is. Every proposal follows ``pool[0]``'s path
    through an episode while it acts alike (:func:`basil_gp.evaluate`'s ``references``).

    Returns:
        ``(index, bound, returns)``: the finalist whose paired gain in fitness over
        ``pool[0]``, on all its episodes, has the highest lower bound (mean −
        ``significance`` · se), if that bound is above 0, else index 0; the bound; and
        the returns of the chosen policy on all its episodes.
    """
    evaluator, lam = toolbox.evaluator, toolbox.evaluator.lam
    alive = list(range(len(pool)))  # the rows of ``returns``
    returns = np.zeros((len(pool), 0))
    done = 0

    def run_on(rows: list[int], upto: int) -> None:
        """Keep ``rows`` (0, the policy, first) of ``alive`` and run them to ``upto``."""
        nonlocal alive, returns, done
        alive, returns = [alive[i] for i in rows], returns[rows]
        more, _ = evaluator.returns([pool[j] for j in alive], seeds[done:upto], map=toolbox.map,
                                    references=[-1] + [0] * (len(alive) - 1))
        returns, done = np.concatenate([returns, more], axis=1), upto

    for stage, upto in enumerate(stages):
        if stage:  # the best 1 / halving of the last stage go on
            keep = max(1, -(-(len(alive) - 1) // halving))
            run_on([0, *_ranked([pool[j] for j in alive], returns, lam)[:keep]], upto)
        else:
            run_on(list(range(len(alive))), upto)
    pick, bound = _significant_best([pool[j] for j in alive], returns, lam, significance)
    for upto in extend:
        mean, _ = _paired_gain([pool[j] for j in alive], returns, lam)
        ahead = [i + 1 for i in np.flatnonzero(mean > 0)]
        if pick or not ahead or upto <= done:
            break
        run_on([0, *ahead], upto)
        pick, bound = _significant_best([pool[j] for j in alive], returns, lam, significance)
    return alive[pick] if pick else 0, bound, returns[pick]


def _paired_gain(pool, returns: np.ndarray, lam: float) -> tuple[np.ndarray, np.ndarray]:
    """Mean and standard error of each of ``pool[1:]``'s gain in fitness over ``pool[0]``,
    episode by episode (``returns``: ``[len(pool), E]`` on the same episodes)."""
    diff = returns[1:] - returns[0]
    extra = np.array([p.complexity - pool[0].complexity for p in pool[1:]])
    se = diff.std(axis=1) / np.sqrt(max(diff.shape[1], 1))
    return diff.mean(axis=1) - lam * extra, se


def _ranked(pool, returns: np.ndarray, lam: float) -> list[int]:
    """Indices of ``pool[1:]`` (into ``pool``) by their mean paired gain, best first."""
    mean, _ = _paired_gain(pool, returns, lam)
    return [int(j) + 1 for j in np.argsort(-mean, kind="stable")]


def _significant_best(pool, returns: np.ndarray, lam: float, z: float) -> tuple[int, float]:
    """The proposal (index into ``pool``; 0: the policy itself) whose paired gain has the
    highest mean − z · se, if that is above 0; and that lower bound."""
    mean, se = _paired_gain(pool, returns, lam)
    bound = mean - z * se
    if not len(bound) or bound.max() <= 0:
        return 0, 0.0
    best = int(np.argmax(bound))
    return best + 1, float(bound[best])


def _set_fitness(policy: Policy, returns: np.ndarray, evaluator) -> None:
    policy.n_episodes = len(returns)
    policy.mean_return = float(returns.mean())
    policy.fitness.values = (evaluator.fitness(policy.mean_return, policy),)


def _holds(p: Predicate, obs: np.ndarray) -> np.ndarray:
    column = obs[:, p.dim]
    return column > p.threshold if p.op == ">" else column < p.threshold


def _fires(rule: Rule, obs: np.ndarray) -> np.ndarray:
    return np.logical_and.reduce([_holds(p, obs) for p in rule.predicates])


def _first_firing(fires: np.ndarray, start: int) -> np.ndarray:
    """Per state, the first rule from ``start`` on that fires (``R``: the fallback)."""
    rest = fires[start:]
    n_rules = fires.shape[0]
    if not len(rest):
        return np.full(fires.shape[1], n_rules)
    return np.where(rest.any(axis=0), rest.argmax(axis=0) + start, n_rules)


def _top(values: np.ndarray, k: int) -> np.ndarray:
    """Indices of the ``k`` largest finite values, largest first."""
    k = min(k, int(np.isfinite(values).sum()))
    if k <= 0:
        return np.empty(0, dtype=np.intp)
    idx = np.argpartition(-values, k - 1)[:k]
    return idx[np.argsort(-values[idx], kind="stable")]
