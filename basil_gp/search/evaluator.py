"""Fitness of a population: one batched rollout per chunk, through any ``map``.

Fitness = mean return − λ · number of predicates. Episode seeds belong to episodes,
never to workers, so the result does not depend on how the work is split.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..language.policy import Policy

SEARCH_SEED_LIMIT = 500_000
VALIDATION_SEED = 500_000
TEST_SEED = 1_000_000


def search_seeds(seed: int, generation: int, episodes: int) -> np.ndarray:
    """The reset seeds of generation ``generation``'s search episodes (all below 500,000).

    They depend only on the run's seed and the generation, so a resumed run or a run
    on any number of workers uses the same episodes.

    Example:
        >>> a = search_seeds(0, 1, 5)
        >>> bool((a == search_seeds(0, 1, 5)).all()), bool((a < 500_000).all()), len(set(a))
        (True, True, 5)
    """
    rng = np.random.default_rng([int(seed), int(generation), 0xBA51])
    return rng.choice(SEARCH_SEED_LIMIT, size=episodes, replace=False)


def confirm_seeds(seed: int, generation: int, episodes: int, exclude=()) -> np.ndarray:
    """Reset seeds of generation ``generation``'s confirmation episodes (below 500,000),
    from a stream of their own and never one of ``exclude`` (its search episodes).

    Example:
        >>> search = search_seeds(0, 1, 5)
        >>> c = confirm_seeds(0, 1, 20, exclude=search)
        >>> len(set(c)), bool((c < 500_000).all()), bool(set(c) & set(search))
        (20, True, False)
        >>> bool((c == confirm_seeds(0, 1, 20, exclude=search)).all())
        True
    """
    return _fresh_seeds([int(seed), int(generation), 0xC0F1], episodes, exclude)


def extension_seeds(seed: int, key: int, episodes: int, exclude=()) -> np.ndarray:
    """Reset seeds that lengthen the race of the round of policy iteration called with
    ``key`` (below 500,000), from a stream of their own and never one of ``exclude``
    (the round's other episodes).

    Example:
        >>> b, v = improve_seeds(0, 0, 16, 100, key=7)
        >>> more = extension_seeds(0, 7, 500, exclude=np.concatenate([b, v]))
        >>> len(set(more)), bool(set(more) & (set(b) | set(v)))
        (500, False)
    """
    return _fresh_seeds([int(seed), int(key), 0xE7E4], episodes, exclude)


def _fresh_seeds(entropy: list[int], episodes: int, exclude) -> np.ndarray:
    """``episodes`` distinct seeds below 500,000 from the stream ``entropy``, none of
    ``exclude``."""
    rng = np.random.default_rng(entropy)
    drawn = rng.choice(SEARCH_SEED_LIMIT, size=episodes, replace=False)
    while True:  # a clash is rare (5 of 500,000 seeds); redraw only the clashing ones
        _, first = np.unique(drawn, return_index=True)
        clash = np.isin(drawn, exclude)
        clash[np.setdiff1d(np.arange(len(drawn)), first)] = True  # repeats, too
        if not clash.any():
            return drawn
        drawn[clash] = rng.integers(SEARCH_SEED_LIMIT, size=int(clash.sum()))


def improve_seeds(seed: int, round_: int, branch: int, verify: int, *, key: int = 0):
    """Reset seeds of round ``round_`` of :func:`basil_gp.search.edits.improve` (called with
    ``key``): ``branch`` episodes to branch on and ``verify`` others to check proposals
    on (below 500,000).

    Example:
        >>> b, v = improve_seeds(0, 0, 100, 500)
        >>> len(b), len(v), bool(set(b) & set(v)), bool((v < 500_000).all())
        (100, 500, False, True)
    """
    rng = np.random.default_rng([int(seed), int(key), int(round_), 0x1A9B])
    drawn = rng.choice(SEARCH_SEED_LIMIT, size=branch + verify, replace=False)
    return drawn[:branch], drawn[branch:]


def tune_seeds(seed: int, round_: int, episodes: int) -> np.ndarray:
    """Reset seeds of round ``round_`` of :func:`basil_gp.search.tuning.tune`, from a
    stream of their own (below 500,000).

    Example:
        >>> s = tune_seeds(0, 0, 1500)
        >>> len(set(s)), bool((s < 500_000).all()), bool((s == tune_seeds(0, 0, 1500)).all())
        (1500, True, True)
    """
    rng = np.random.default_rng([int(seed), int(round_), 0x7E5E])
    return rng.choice(SEARCH_SEED_LIMIT, size=episodes, replace=False)


def validation_seeds(episodes: int) -> np.ndarray:
    """Seeds of the validation episodes: 500,000 + i.

    Example:
        >>> validation_seeds(3)
        array([500000, 500001, 500002])
    """
    return VALIDATION_SEED + np.arange(episodes)


def test_seeds(episodes: int = 1000) -> np.ndarray:
    """Seeds of the reported held-out test episodes: 1,000,000 + i.

    Example:
        >>> from basil_gp import evaluate, parse
        >>> seeds = test_seeds(1000)
        >>> int(seeds[0]), int(seeds[-1])
        (1000000, 1000999)
        >>> returns = evaluate(parse("if s[3] > 0 then 1 else 0"), "CartPole-v1", seeds=seeds)
        >>> returns.shape
        (1, 1000)
    """
    return TEST_SEED + np.arange(episodes)


test_seeds.__test__ = False  # type: ignore[attr-defined]  # not a pytest test


def rollout_chunk(job: tuple) -> tuple[np.ndarray, np.ndarray | None]:
    """Evaluate one chunk: ``(task, policies, seeds, behaviour, max_batch, max_steps)``
    (``max_steps``: the episodes' time limit, ``None`` for the task's own), optionally
    followed by the ``backend`` and the ``references`` of :func:`~basil_gp.evaluate`.

    Returns the returns ``[P, E]`` and, when asked for, the mean of each state variable
    over every visited state ``[P, D]``. A module-level function, so it pickles.

    Example:
        >>> from basil_gp import parse
        >>> p = parse("if s[2] > 0 then 1 else 0")
        >>> rollout_chunk(("CartPole-v1", [p], [0, 1], False, None, None))
        (array([[41., 51.]]), None)
        >>> rollout_chunk(("CartPole-v1", [p], [0, 1], False, None, 45))
        (array([[41., 45.]]), None)
        >>> returns, behaviour = rollout_chunk(("CartPole-v1", [p], [0, 1], True, None, None))
        >>> behaviour.shape
        (1, 4)
    """
    from ..engine import evaluate

    task, policies, seeds, behaviour, max_batch, max_steps, *rest = job
    backend = rest[0] if rest else "auto"
    references = rest[1] if len(rest) > 1 else None
    run = dict(seeds=seeds, max_batch=max_batch, max_steps=max_steps, backend=backend,
               references=references)
    if not behaviour:
        return evaluate(policies, task, **run), None
    details = evaluate(policies, task, **run, details=True)
    weights = details.lengths[:, :, None]
    visited = np.maximum(details.lengths.sum(axis=1), 1)[:, None]
    return details.returns, (details.state_mean * weights).sum(axis=1) / visited


def _local(references: Sequence[int] | None, first: int, n: int) -> list[int] | None:
    """``references`` of the chunk of ``n`` policies from ``first`` on, as indices into
    it (``-1`` where a policy's reference lies outside the chunk)."""
    if references is None:
        return None
    return [r - first if first <= r < first + n else -1 for r in references[first:first + n]]


def distinct_fittest(ranked: Sequence[Policy], k: int) -> list[Policy]:
    """The first ``k`` of ``ranked`` (fittest first), behavioural twins (the same
    :func:`episode_signature`) counted once: the later twins only fill the places that
    distinct behaviours leave empty.

    Example:
        >>> class P:
        ...     def __init__(self, signature): self.signature = signature
        >>> [p.signature for p in distinct_fittest([P("a"), P("a"), P("b")], 2)]
        ['a', 'b']
    """
    chosen: list[Policy] = []
    twins: list[Policy] = []
    seen: set = set()
    for policy in ranked:
        signature = getattr(policy, "signature", None)
        if signature is not None and signature in seen:
            twins.append(policy)
            continue
        seen.add(signature)
        chosen.append(policy)
        if len(chosen) == k:
            return chosen
    return chosen + twins[: k - len(chosen)]


def episode_signature(seeds, returns, mean_state) -> str:
    """A digest of what a policy did on some episodes: their seeds, its returns and its
    mean visited state. Two policies that take the same action in every state they visit
    (one, say, with a rule that never fires) get the same signature; different
    trajectories almost surely give different mean states, so different signatures.

    Example:
        >>> from basil_gp import parse
        >>> evaluator = Evaluator("CartPole-v1")
        >>> twins = [parse("if s[2] > 0 then 1 else 0"),
        ...          parse("if s[0] > 99 then 0 elif s[2] > 0 then 1 else 0"),
        ...          parse("if s[3] > 0 then 1 else 0")]
        >>> evaluator(twins, [0, 1, 2], signatures=True)
        3
        >>> [p.signature == twins[0].signature for p in twins]
        [True, True, False]
    """
    return _signatures(seeds, np.asarray(returns)[None], np.asarray(mean_state)[None])[0]


def _signatures(seeds, returns: np.ndarray, states: np.ndarray) -> list[str]:
    """:func:`episode_signature` of each row of ``returns`` ``[P, E]`` and ``states``
    ``[P, D]`` on the same ``seeds``: the same digests, the seeds hashed once."""
    prefix = hashlib.blake2b(digest_size=12)
    prefix.update(np.ascontiguousarray(seeds, dtype=np.float64).tobytes())
    returns = np.ascontiguousarray(returns, dtype=np.float64)
    states = np.ascontiguousarray(states, dtype=np.float64)
    out = []
    for row, state in zip(returns, states):
        digest = prefix.copy()
        digest.update(row.tobytes())
        digest.update(state.tobytes())
        out.append(digest.hexdigest())
    return out


@dataclass(frozen=True)
class Evaluator:
    """Sets the fitness of policies from batched rollouts.

    Attributes:
        task: the task (an id or a :class:`~basil_gp.TaskSpec`; it travels to workers).
        lam: λ, the penalty per predicate.
        behaviour: also record each policy's mean visited state (for descriptors).
        chunk_size: policies per batched rollout (0: the whole population at once).
        max_batch: most simultaneous environments inside one rollout.
        horizon: the time limit of the episodes that set fitness (``None``: the task's
            own). A shorter one stops a failing policy's episodes early, where most
            search time goes on tasks whose good episodes are short (Acrobot-v1); its
            fitness is then a mean return over truncated episodes. :meth:`returns`
            keeps the task's limit unless told otherwise.
        backend: how episodes run (:func:`~basil_gp.evaluate`'s ``backend``).
        jobs: the fewest jobs a call of :meth:`returns` is split into (the workers of
            its ``map`` times a few; 1: no split of the episodes).

    Example:
        >>> from basil_gp import parse
        >>> evaluator = Evaluator("CartPole-v1", lam=1.0)
        >>> p = parse("if s[2] > 0 then 1 else 0")
        >>> evaluator([p], [0, 1]), p.mean_return, p.fitness.values, p.n_episodes
        (1, 46.0, (45.0,), 2)
        >>> _ = evaluator([p], [2, 3])  # merged: the estimate now rests on 4 episodes
        >>> p.mean_return, p.n_episodes
        (40.75, 4)
    """

    task: Any
    lam: float = 1.0
    behaviour: bool = False
    chunk_size: int = 0
    max_batch: int | None = None
    horizon: int | None = None
    backend: str = "auto"
    jobs: int = 1

    def fitness(self, mean_return: float, policy: Policy) -> float:
        """Mean return − λ · predicates."""
        return float(mean_return) - self.lam * policy.complexity

    def returns(
        self,
        policies: Sequence[Policy],
        seeds,
        map: Callable = map,
        behaviour: bool | None = None,
        max_steps: int | None = None,
        references: Sequence[int] | None = None,
    ):
        """Returns ``[P, E]`` and behaviours (or ``None``), chunked through ``map``.

        ``behaviour`` overrides the evaluator's own setting for this call; ``max_steps``
        is the episodes' time limit (``None``: the task's own); ``references`` are
        :func:`~basil_gp.evaluate`'s (within a chunk; one in another chunk is dropped).
        Where the policies make fewer chunks than ``jobs`` (a race of a few policies, a
        validation of one), the episodes are split too, so that every worker has some;
        the returns are the same either way.
        """
        behaviour = self.behaviour if behaviour is None else behaviour
        plain = [Policy(p, p.fallback) for p in policies]  # no fitness travels to workers
        size = self.chunk_size or max(len(plain), 1)
        seeds = np.asarray(seeds, dtype=np.int64)
        groups = [plain[i : i + size] for i in range(0, len(plain), size)]
        if not groups:
            return np.zeros((0, len(seeds))), None
        parts = 1  # a behaviour is a mean over all of a policy's episodes: never split
        if not behaviour and len(groups) < self.jobs:
            parts = max(1, min(len(seeds), -(-self.jobs // len(groups))))
        episode_parts = np.array_split(seeds, parts)
        jobs = [
            (self.task, group, part, behaviour, self.max_batch, max_steps, self.backend,
             _local(references, g * size, len(group)))
            for g, group in enumerate(groups)
            for part in episode_parts
        ]
        results = list(map(rollout_chunk, jobs))
        rows = [
            np.concatenate([r for r, _ in results[g * parts : (g + 1) * parts]], axis=1)
            for g in range(len(groups))
        ]
        returns = np.concatenate(rows, axis=0)
        states = np.concatenate([b for _, b in results]) if behaviour else None
        return returns, states

    def __call__(
        self,
        population: Sequence[Policy],
        seeds,
        *,
        map: Callable = map,
        merge: bool = True,
        signatures: bool = False,
        references: Sequence[int] | None = None,
    ) -> int:
        """Evaluate ``population`` on ``seeds`` (episodes cut at ``horizon``) in place;
        returns how many were evaluated.

        With ``merge``, a policy that already has a valid fitness (an elite carried over)
        adds the new episodes to its old ones, so its estimate sharpens every generation.
        With ``signatures``, each policy's ``signature`` becomes the
        :func:`episode_signature` of these episodes. ``references`` (say, each child's
        parent) are :func:`~basil_gp.evaluate`'s: the same fitness, found faster.
        """
        if not population:
            return 0
        returns, states = self.returns(
            population, seeds, map=map, behaviour=self.behaviour or signatures,
            max_steps=self.horizon, references=references,
        )
        digests = _signatures(seeds, returns, states) if signatures else None
        totals = returns.sum(axis=1)  # row by row, as each row's own sum adds (the same bits)
        for i, policy in enumerate(population):
            if digests is not None:
                policy.signature = digests[i]
            n_new = returns.shape[1]
            total = float(totals[i])
            new_behaviour = states[i] if self.behaviour else None
            if merge and policy.fitness.valid and policy.n_episodes > 0:
                n_old = policy.n_episodes
                total += policy.mean_return * n_old  # type: ignore[operator]
                if new_behaviour is not None and policy.behaviour is not None:
                    new_behaviour = np.asarray(policy.behaviour) * n_old + new_behaviour * n_new
                    new_behaviour = new_behaviour / (n_old + n_new)
                n_new += n_old
            policy.n_episodes = n_new
            policy.mean_return = total / n_new
            if new_behaviour is not None:
                new_behaviour = tuple(float(v) for v in new_behaviour)
            policy.behaviour = new_behaviour
            policy.fitness.values = (self.fitness(policy.mean_return, policy),)
        return len(population)
