"""Threshold tuning of one policy: each threshold moved on a lattice finer than its set,
the moves raced on fresh episodes.

The genetic algorithm and the edits place thresholds on the task's threshold sets
(MountainCar-v0's velocity every 0.0025). The best threshold of a rule often lies
between two of them: MountainCar-v0's ``velocity < 0.015`` (−98.96 on the test
episodes) does better as ``velocity < 0.01775`` (−98.59). :func:`tune` proposes every
such move of one threshold, up to one step of its set either way on a lattice
``resolution`` times finer, and races them all against the policy, paired episode by
episode, as the edits race theirs; the round's best replaces the policy only if its
gain is clearly above zero, and the next round starts from there.

Example:
    >>> import basil_gp as bg
    >>> tb = bg.make_toolbox("MountainCar-v0", seed=0)
    >>> start = bg.parse("if s[1] < 0.015 and s[0] > -0.45 then 0 "
    ...                  "elif s[1] < 0 and s[0] > -0.9 then 0 else 2")
    >>> tuned, log = tune(start, tb, rounds=1)
    >>> log[0]["accepted"], tuned[0].predicates[0].threshold
    (True, 0.017)
    >>> bg.evaluate([start, tuned], "MountainCar-v0", seeds=bg.validation_seeds(1000)).mean(1)
    array([-98.699, -98.397])
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ..language.policy import Policy, Predicate, Rule
from .edits import RACE, _race, _set_fitness
from .evaluator import tune_seeds

RESOLUTION = 10  # lattice points a step of a threshold set is cut into
# A move is kept at 1.0 standard errors of its paired gain, as the final edits keep
# theirs: basil evolve then checks the result on the validation episodes
SIGNIFICANCE = 1.0


def lattice_step(values: Sequence[float], resolution: int = RESOLUTION) -> float:
    """The tuning lattice's step for a variable with threshold set ``values``: its
    smallest gap (:func:`set_step`) over ``resolution``, to two significant digits
    (readable thresholds).

    Example:
        >>> lattice_step((-0.005, -0.0025, 0.0, 0.0025)), lattice_step((0.0, 3.0))
        (0.00025, 0.3)
        >>> lattice_step((1.0,))
        0.1
    """
    return float(f"{set_step(values) / resolution:.2g}")


def set_step(values: Sequence[float]) -> float:
    """The smallest gap between two values of a threshold set (1 for a single value)."""
    gaps = np.diff(np.unique(np.asarray(values, dtype=float)))
    return float(gaps.min()) if len(gaps) else 1.0


def shifted_thresholds(values: Sequence[float], current: float,
                       resolution: int = RESOLUTION) -> list[float]:
    """The thresholds a tuning move may put in place of ``current``: the points of the
    lattice (:func:`lattice_step`) within one step of the set from ``current``, itself
    excluded, each rounded to the lattice's digits.

    Example:
        >>> shifted_thresholds((0.0, 1.0, 2.0), 1.0, resolution=4)
        [0.0, 0.25, 0.5, 0.75, 1.25, 1.5, 1.75, 2.0]
        >>> shifted_thresholds((0.0, 1.0), 0.37, resolution=2)
        [-0.5, 0.0, 0.5, 1.0]
    """
    reach, step = set_step(values), lattice_step(values, resolution)
    digits = max(0, -math.floor(math.log10(step)) + 1)
    slack = 1e-9 * reach
    lowest = math.ceil((current - reach - slack) / step)
    highest = math.floor((current + reach + slack) / step)
    points = {round(k * step, digits) for k in range(lowest, highest + 1)}
    return sorted(p for p in points if p != current and abs(p - current) <= reach + slack)


def threshold_moves(policy: Policy, thresholds: Sequence[Sequence[float]],
                    resolution: int = RESOLUTION) -> list[Policy]:
    """Every policy that differs from ``policy`` in one threshold, moved as
    :func:`shifted_thresholds` allows (``thresholds``: the sets, per variable)."""
    moves = []
    for i, rule in enumerate(policy):
        for j, predicate in enumerate(rule.predicates):
            for value in shifted_thresholds(thresholds[predicate.dim], predicate.threshold,
                                            resolution):
                predicates = list(rule.predicates)
                predicates[j] = Predicate(predicate.dim, predicate.op, value)
                rules = list(policy)
                rules[i] = Rule(tuple(predicates), rule.action)
                moves.append(Policy(rules, policy.fallback))
    return moves


def tune(
    policy: Policy,
    toolbox,
    rounds: int,
    *,
    resolution: int = RESOLUTION,
    significance: float = SIGNIFICANCE,
    stages: Sequence[int] = RACE,
):
    """Threshold tuning from ``policy``: at most ``rounds`` rounds.

    Each round races every :func:`threshold_moves` move of the policy against it on
    fresh episodes (:func:`~basil_gp.search.evaluator.tune_seeds`), paired episode by
    episode: all run
    ``stages[0]`` episodes, the best quarter go on to ``stages[1]``, and so on. The
    finalist with the highest lower bound on its paired gain in fitness (mean −
    ``significance`` standard errors) replaces the policy if that bound is above zero;
    the search stops at the first round that keeps the policy. A move changes no
    predicate count, so the gain is one of return alone.

    Args:
        policy: where to start.
        toolbox: from :func:`basil_gp.make_toolbox` (task, threshold sets, λ, seed, map).
        rounds: the most rounds.
        resolution: lattice points a step of a threshold set is cut into.
        significance: standard errors a gain must clear.
        stages: the race's episodes, stage by stage (the edits' own by default).

    Returns:
        ``(policy, log)``: the tuned policy (its fitness from the race that kept it)
        and one record per round: ``round``, ``move`` (``"tune"``), ``gain`` (the kept
        move's lower bound; 0 if none) and ``accepted``.

    Example:
        >>> from basil_gp import make_toolbox, parse, unparse
        >>> tb = make_toolbox("MountainCar-v0", seed=0)
        >>> tuned, log = tune(parse("if s[1] < 0.015 then 0 else 2"), tb, rounds=2)
        >>> [r["accepted"] for r in log], unparse(tuned).splitlines()[0]
        ([True, True], 'if s[1] < 0.01 then 0')
    """
    current = Policy(list(policy), policy.fallback)
    log: list[dict] = []
    for round_ in range(rounds):
        moves = threshold_moves(current, toolbox.space.thresholds, resolution)
        if not moves:
            break
        seeds = tune_seeds(toolbox.seed, round_, stages[-1])
        best, bound, returns = _race([current, *moves], seeds, toolbox, significance,
                                     stages=stages)
        log.append(dict(round=round_, move="tune", gain=bound, accepted=best > 0))
        if not best:
            break
        current = moves[best - 1]
        _set_fitness(current, returns, toolbox.evaluator)
    return current, log
