"""The data model: predicates, rules and rule-list policies.

Nothing here knows about text, files or Gymnasium.
"""

from __future__ import annotations

import copy
import math
import operator
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Literal

from deap import base

Op = Literal["<", ">"]
_ATOMIC = (int, float, str, type(None))  # values a copy may share
OPS: tuple[Op, Op] = ("<", ">")


@dataclass(frozen=True, slots=True)
class Predicate:
    """A test ``s[dim] OP threshold`` on one state variable.

    Example:
        >>> p = Predicate(2, ">", -0.02)
        >>> p.holds([0.0, 0.0, 0.1, 0.0])
        True
    """

    dim: int
    op: Op
    threshold: float

    def __post_init__(self) -> None:
        if self.op not in OPS:
            raise ValueError(f"op must be '<' or '>', got {self.op!r}")
        if isinstance(self.dim, bool) or operator.index(self.dim) < 0:
            raise ValueError(f"dim must be a non-negative int, got {self.dim!r}")
        object.__setattr__(self, "dim", operator.index(self.dim))
        object.__setattr__(self, "threshold", float(self.threshold))
        if not math.isfinite(self.threshold):
            raise ValueError(f"threshold must be a finite number, got {self.threshold!r}")

    # Immutable: a copy is the object itself, and it pickles as its three fields.
    def __copy__(self) -> Predicate:
        return self

    def __deepcopy__(self, memo) -> Predicate:
        return self

    def __reduce__(self):
        return (Predicate, (self.dim, self.op, self.threshold))

    def holds(self, state) -> bool:
        """Whether the predicate is true on ``state`` (a sequence of numbers).

        The comparison is exact: the state value (a float32 observation, say) is widened
        to a Python float before it meets the threshold.
        """
        value = float(state[self.dim])
        return value > self.threshold if self.op == ">" else value < self.threshold


@dataclass(frozen=True, slots=True)
class Rule:
    """``if p1 and p2 and ... then action``; immutable and hashable.

    Example:
        >>> r = Rule((Predicate(0, ">", 0.3),), 2)
        >>> r.fires([0.5, 0.0]), r.action
        (True, 2)
    """

    predicates: tuple[Predicate, ...]
    action: int

    def __post_init__(self) -> None:
        object.__setattr__(self, "predicates", tuple(self.predicates))
        if not self.predicates:
            raise ValueError("a rule needs at least one predicate")
        if isinstance(self.action, bool) or operator.index(self.action) < 0:
            raise ValueError(f"action must be a non-negative int, got {self.action!r}")
        object.__setattr__(self, "action", operator.index(self.action))

    def __copy__(self) -> Rule:
        return self

    def __deepcopy__(self, memo) -> Rule:
        return self

    def __reduce__(self):
        return (Rule, (self.predicates, self.action))

    def fires(self, state) -> bool:
        """Whether every predicate holds on ``state``."""
        return all(p.holds(state) for p in self.predicates)


class PolicyFitness(base.Fitness):
    """Single-objective, maximised fitness (DEAP ``weights = (1.0,)``).

    Defined at module level so policies pickle without ``deap.creator``.

    Example:
        >>> import pickle
        >>> p = Policy([Rule((Predicate(0, ">", 0.0),), 1)])
        >>> p.fitness.valid
        False
        >>> p.fitness.values = (3.0,)
        >>> p.fitness > PolicyFitness((2.0,)), pickle.loads(pickle.dumps(p)).fitness.values
        (True, (3.0,))
    """

    weights = (1.0,)

    def _values(self) -> tuple:
        # DEAP divides each weighted value by its weight, a tuple made anew on every
        # read; with the weight 1.0 the weighted values are the values, bit for bit
        return self.wvalues

    values = property(_values, base.Fitness.setValues, base.Fitness.delValues,
                      base.Fitness.values.__doc__)

    def __deepcopy__(self, memo) -> PolicyFitness:
        return self.copy()

    def copy(self) -> PolicyFitness:
        """A copy (DEAP's copies through ``__init__`` and its checks; the values are the
        only state)."""
        new = PolicyFitness.__new__(PolicyFitness)
        new.wvalues = self.wvalues
        return new


class Policy(list):
    """An ordered list of :class:`Rule` plus a ``fallback`` action; first match wins.

    A DEAP individual: it carries ``fitness`` (a :class:`PolicyFitness`) and, once
    evaluated, ``mean_return`` (mean episode return over ``n_episodes`` episodes),
    ``behaviour`` (mean of each state variable over the visited states, or ``None``) and
    ``signature`` (a digest of what it did on its generation's episodes, or ``None``).
    Equality is structural: rules, order and fallback.

    Set only where they apply, never by the constructor: an archive's elite has its
    ``cell`` and ``descriptor``; a chosen policy its ``validation`` mean and a held-out
    ``test`` (``{"mean": ..., "std": ...}``); a child of a generation its ``parent``,
    the index in its population of the elite it was bred from (``None`` for the elites).

    Example:
        >>> p = Policy([Rule((Predicate(2, ">", -0.02),), 1)], fallback=0)
        >>> p.act([0.0, 0.0, 0.1, 0.0]), p.act([0.0, 0.0, -0.1, 0.0])
        (1, 0)
        >>> p.n_rules, p.complexity
        (1, 1)
    """

    # Attributes set after construction (declared for type checkers; no default).
    cell: tuple[int, ...]
    descriptor: tuple[float, ...]
    validation: float
    test: dict[str, float]
    parent: int | None

    def __init__(self, rules: Iterable[Rule] = (), fallback: int = 0):
        super().__init__(rules)
        if isinstance(fallback, bool) or operator.index(fallback) < 0:
            raise ValueError(f"fallback must be a non-negative int, got {fallback!r}")
        self.fallback = operator.index(fallback)
        self.fitness = PolicyFitness()
        self.mean_return: float | None = None
        self.n_episodes = 0
        self.behaviour: tuple[float, ...] | None = None
        self.signature: str | None = None

    def __deepcopy__(self, memo) -> Policy:
        return self._copy(memo)

    def clone(self) -> Policy:
        """A deep copy, as ``copy.deepcopy`` makes it: the rules (immutable) are shared,
        the fitness and every other attribute copied. The toolbox's ``clone``, called
        for every child of a generation, without ``copy.deepcopy``'s dispatch.

        Example:
            >>> p = Policy([Rule((Predicate(0, ">", 0.3),), 1)])
            >>> p.fitness.values = (2.0,)
            >>> q = p.clone()
            >>> q == p, q.fitness.values, q.fitness is p.fitness, q[0] is p[0]
            (True, (2.0,), False, True)
        """
        return self._copy(None)

    def _copy(self, memo: dict | None) -> Policy:
        new = type(self).__new__(type(self))
        if memo is not None:  # copy.deepcopy's: an attribute may refer back to the policy
            memo[id(self)] = new
        list.__init__(new, self)
        copied = new.__dict__
        for name, value in self.__dict__.items():
            if isinstance(value, _ATOMIC) or (
                type(value) is tuple and all(isinstance(v, _ATOMIC) for v in value)
            ):
                copied[name] = value
            elif type(value) is PolicyFitness:
                copied[name] = value.copy()
            else:
                copied[name] = copy.deepcopy(value, memo)
        return new

    def act(self, state) -> int:
        """The action the policy picks on ``state`` (the interpreted, reference path)."""
        for rule in self:
            if rule.fires(state):
                return rule.action
        return self.fallback

    def firing_rule(self, state) -> int | None:
        """0-based index of the rule that fires on ``state``, or ``None`` for the fallback."""
        for i, rule in enumerate(self):
            if rule.fires(state):
                return i
        return None

    @property
    def n_rules(self) -> int:
        """Number of rules (the fallback is not a rule)."""
        return len(self)

    @property
    def complexity(self) -> int:
        """Total number of predicates, the paper's complexity."""
        return complexity(self)

    def __eq__(self, other) -> bool:
        if not isinstance(other, Policy):
            return NotImplemented
        return self.fallback == other.fallback and list.__eq__(self, other)

    def __ne__(self, other) -> bool:
        eq = self.__eq__(other)
        return eq if eq is NotImplemented else not eq

    __hash__ = None  # mutable, like list

    def key(self) -> tuple:
        """A hashable structural key: equal policies have equal keys."""
        return (tuple(self), self.fallback)

    def __repr__(self) -> str:
        return f"Policy({list.__repr__(self)}, fallback={self.fallback})"


def complexity(policy: Policy) -> int:
    """Total number of predicates over all rules.

    Example:
        >>> complexity(Policy([Rule((Predicate(0, "<", 1.0), Predicate(1, ">", 0.0)), 1)]))
        2
    """
    return sum(len(rule.predicates) for rule in policy)


def n_rules(policy: Policy) -> int:
    """Number of rules of ``policy``.

    Example:
        >>> n_rules(Policy([Rule((Predicate(0, "<", 1.0),), 1)]))
        1
    """
    return len(policy)
