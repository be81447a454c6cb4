"""A count of the steps taken in Gymnasium's own environments, wherever they run.

Every ``env.step`` of the generic path (:mod:`basil_gp.engine.generic`, the branches of
:mod:`basil_gp.engine.branching`) adds to a count kept per thread. A
:class:`CountingMap` wraps a ``map``-like callable (the builtin, a worker pool, a Dask
client) so that each job returns the steps it took beside its result, and sums them:
the count of a search is then the same at any worker count, as its archive is. The
native kernels' steps cost next to nothing and are not counted.

Example:
    >>> from basil_gp import parse
    >>> from basil_gp.search.evaluator import rollout_chunk
    >>> counting = CountingMap()
    >>> job = ("CartPole-v1", [parse("if s[2] > 0 then 1 else 0")], [0, 1], False, None, None,
    ...        "gymnasium")
    >>> [returns.tolist() for returns, _ in counting(rollout_chunk, [job])]
    [[[41.0, 51.0]]]
    >>> counting.steps  # 41 + 51
    92
"""

from __future__ import annotations

import builtins
import threading
from collections.abc import Callable, Iterable

_LOCAL = threading.local()


def count(n: int) -> None:
    """Add ``n`` steps to this thread's count."""
    _LOCAL.taken = taken() + int(n)


def taken() -> int:
    """The Gymnasium steps this thread has taken so far."""
    return getattr(_LOCAL, "taken", 0)


class Counted:
    """``func`` returning ``(result, steps its call took)``; pickles where ``func`` does.

    Example:
        >>> Counted(abs)(-3)
        (3, 0)
    """

    def __init__(self, func: Callable):
        self.func = func

    def __call__(self, *args):
        before = taken()
        result = self.func(*args)
        return result, taken() - before


class CountingMap:
    """A ``map``-like callable that runs each call through ``map`` and counts the
    Gymnasium steps its jobs take, wherever they run.

    Attributes:
        map: the ``map``-like callable the jobs go to.
        steps: the steps counted so far.

    Example:
        >>> counting = CountingMap()
        >>> counting(abs, [-1, 2]), counting.steps
        ([1, 2], 0)
    """

    def __init__(self, map: Callable = builtins.map):
        self.map = map
        self.steps = 0

    def __call__(self, func: Callable, *iterables: Iterable) -> list:
        results = []
        for result, steps in self.map(Counted(func), *iterables):
            self.steps += steps
            results.append(result)
        return results

    def taken(self) -> int:
        """The steps counted so far."""
        return self.steps
