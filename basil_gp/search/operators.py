"""Genetic operators on rule-list policies: plain functions, ``rng`` passed in.

Every operator keeps the invariants of a :class:`SearchSpace`: the rule count (exact or
bounded), 1..``max_predicates`` predicates per rule, valid dimensions and actions, and
thresholds from the space's threshold sets. Mutations and crossover follow DEAP's
conventions: they change their arguments in place and return a tuple.

Example:
    >>> rng = random.Random(0)
    >>> space = SearchSpace(thresholds=((-1.0, 0.0, 1.0),) * 4, n_actions=2, max_rules=3)
    >>> child, = mutate(random_policy(rng, space), rng, space)
    >>> space.admits(child)
    True
"""

from __future__ import annotations

import bisect
import random
from collections.abc import Sequence
from dataclasses import dataclass, field

from ..language.policy import OPS, Policy, Predicate, Rule

MUTATIONS = ("predicate", "action", "add_rule", "remove_rule", "add_predicate", "drop_predicate")


@dataclass(frozen=True)
class SearchSpace:
    """What the operators may build.

    Attributes:
        thresholds: per state variable, the sorted values a threshold may take.
        n_actions: number of discrete actions.
        n_rules: exact rule count, or ``None``.
        max_rules: upper bound on the rule count (equals ``n_rules`` when that is set).
        max_predicates: most predicates per rule.
        init_rules: most rules of a random initial policy (at most ``max_rules``).

    Example:
        >>> space = SearchSpace(thresholds=((-1.0, 0.0, 1.0),) * 2, n_actions=2, max_rules=3)
        >>> space.min_rules, space.max_rules, space.obs_dim
        (1, 3, 2)
    """

    thresholds: tuple[tuple[float, ...], ...]
    n_actions: int
    n_rules: int | None = None
    max_rules: int = 5
    max_predicates: int = 2
    init_rules: int | None = None
    _sets: tuple = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        sets = tuple(tuple(sorted(float(t) for t in values)) for values in self.thresholds)
        if not sets or any(len(s) == 0 for s in sets):
            raise ValueError("every state variable needs at least one threshold value")
        object.__setattr__(self, "thresholds", sets)
        if self.n_rules is not None:
            if self.n_rules < 1:
                raise ValueError(f"n_rules must be at least 1, got {self.n_rules}")
            object.__setattr__(self, "max_rules", self.n_rules)
        if self.max_rules < 1:
            raise ValueError(f"max_rules must be at least 1, got {self.max_rules}")
        if self.max_predicates < 1:
            raise ValueError(f"max_predicates must be at least 1, got {self.max_predicates}")
        if self.n_actions < 1:
            raise ValueError(f"n_actions must be at least 1, got {self.n_actions}")

    @property
    def obs_dim(self) -> int:
        """Number of state variables."""
        return len(self.thresholds)

    @property
    def min_rules(self) -> int:
        """Fewest rules a policy may have."""
        return self.n_rules if self.n_rules is not None else 1

    def admits(self, policy: Policy) -> bool:
        """Whether ``policy`` keeps every invariant of the space."""
        if not self.min_rules <= len(policy) <= self.max_rules:
            return False
        if not 0 <= policy.fallback < self.n_actions:
            return False
        for rule in policy:
            if not 1 <= len(rule.predicates) <= self.max_predicates:
                return False
            if not 0 <= rule.action < self.n_actions:
                return False
            if any(p.dim >= self.obs_dim for p in rule.predicates):
                return False
        return True


def random_predicate(rng: random.Random, space: SearchSpace) -> Predicate:
    """A predicate over a random variable, operator and threshold of the set.

    Example:
        >>> space = SearchSpace(thresholds=((-1.0, 0.0, 1.0),) * 2, n_actions=3)
        >>> random_predicate(random.Random(0), space)
        Predicate(dim=1, op='>', threshold=-1.0)
    """
    dim = rng.randrange(space.obs_dim)
    return Predicate(dim, rng.choice(OPS), rng.choice(space.thresholds[dim]))


def random_rule(rng: random.Random, space: SearchSpace) -> Rule:
    """A rule with 1..``max_predicates`` random predicates and a random action.

    Example:
        >>> space = SearchSpace(thresholds=((-1.0, 0.0, 1.0),) * 2, n_actions=3)
        >>> rule = random_rule(random.Random(0), space)
        >>> 1 <= len(rule.predicates) <= space.max_predicates, rule.action in (0, 1, 2)
        (True, True)
    """
    size = rng.randint(1, space.max_predicates)
    return Rule(
        tuple(random_predicate(rng, space) for _ in range(size)), rng.randrange(space.n_actions)
    )


def random_policy(rng: random.Random, space: SearchSpace, n_rules: int | None = None) -> Policy:
    """A random policy: ``n_rules`` rules (else the space's exact count, or a random
    count up to ``init_rules``), random actions and a random fallback.

    Example:
        >>> space = SearchSpace(thresholds=((-1.0, 0.0, 1.0),) * 4, n_actions=2, n_rules=2)
        >>> p = random_policy(random.Random(0), space)
        >>> len(p), space.admits(p)
        (2, True)
    """
    if n_rules is None:
        if space.n_rules is not None:
            n_rules = space.n_rules
        else:
            n_rules = rng.randint(1, min(space.init_rules or space.max_rules, space.max_rules))
    rules = [random_rule(rng, space) for _ in range(n_rules)]
    return Policy(rules, fallback=rng.randrange(space.n_actions))


def neighbour_threshold(rng: random.Random, values: Sequence[float], current: float) -> float:
    """A value next to ``current`` in the sorted set ``values`` (one step up or down).

    A ``current`` from outside the set (a hand-written seed) steps onto the nearest value
    below or above it.

    Example:
        >>> rng = random.Random(0)
        >>> neighbour_threshold(rng, (0.0, 0.1, 0.2), 0.1) in (0.0, 0.2)
        True
        >>> neighbour_threshold(rng, (0.0, 0.1, 0.2), 0.0), neighbour_threshold(rng, (0.0,), 5.0)
        (0.1, 0.0)
    """
    if len(values) == 1:
        return values[0]
    i = bisect.bisect_left(values, current)
    if i < len(values) and values[i] == current:
        choices = [j for j in (i - 1, i + 1) if 0 <= j < len(values)]
    else:  # a value from outside the set (a hand-written seed): step onto the set
        choices = [j for j in (i - 1, i) if 0 <= j < len(values)]
    return values[rng.choice(choices)]


def mut_predicate(rng: random.Random, space: SearchSpace, rule: Rule) -> Rule:
    """Change one predicate of ``rule``: its variable, its operator or its threshold.

    Example:
        >>> space = SearchSpace(thresholds=((-1.0, 0.0, 1.0),) * 2, n_actions=3)
        >>> rule = Rule((Predicate(0, ">", 0.0),), 1)
        >>> mut_predicate(random.Random(0), space, rule)
        Rule(predicates=(Predicate(dim=0, op='>', threshold=-1.0),), action=1)
    """
    preds = list(rule.predicates)
    k = rng.randrange(len(preds))
    old = preds[k]
    what = rng.choice(("dim", "op", "threshold", "threshold"))
    if what == "dim" and space.obs_dim > 1:
        dim = rng.choice([d for d in range(space.obs_dim) if d != old.dim])
        preds[k] = Predicate(dim, old.op, rng.choice(space.thresholds[dim]))
    elif what == "op":
        preds[k] = Predicate(old.dim, "<" if old.op == ">" else ">", old.threshold)
    else:
        values = space.thresholds[old.dim]
        preds[k] = Predicate(old.dim, old.op, neighbour_threshold(rng, values, old.threshold))
    return Rule(tuple(preds), rule.action)


def mutate(
    individual: Policy,
    rng: random.Random,
    space: SearchSpace,
    weights: dict[str, float] | None = None,
) -> tuple[Policy]:
    """Apply one mutation, chosen by ``weights`` over :data:`MUTATIONS`, in place.

    A mutation that the space forbids (adding a rule at the maximum, removing the last
    one, any change of the rule count when it is exact) is skipped in the draw.

    Example:
        >>> space = SearchSpace(thresholds=((-1.0, 0.0, 1.0),) * 2, n_actions=3, max_rules=4)
        >>> rng = random.Random(1)
        >>> p = random_policy(rng, space)
        >>> (q,) = mutate(p, rng, space)
        >>> q is p and space.admits(q)
        True
    """
    weights = weights or DEFAULT_WEIGHTS
    allowed = [m for m in MUTATIONS if weights.get(m, 0.0) > 0 and _can(m, individual, space)]
    if allowed:
        kind = rng.choices(allowed, weights=[weights[m] for m in allowed])[0]
        _MUTATORS[kind](individual, rng, space)
    del individual.fitness.values
    return (individual,)


DEFAULT_WEIGHTS: dict[str, float] = {
    "predicate": 0.45,
    "action": 0.2,
    "add_rule": 0.1,
    "remove_rule": 0.1,
    "add_predicate": 0.075,
    "drop_predicate": 0.075,
}


def _can(kind: str, policy: Policy, space: SearchSpace) -> bool:
    exact = space.n_rules is not None
    if kind == "add_rule":
        return exact or len(policy) < space.max_rules  # exact: replace a rule instead
    if kind == "remove_rule":
        return not exact and len(policy) > 1
    if kind == "add_predicate":
        return any(len(r.predicates) < space.max_predicates for r in policy)
    if kind == "drop_predicate":
        return any(len(r.predicates) > 1 for r in policy)
    return True


def _mut_predicate(policy: Policy, rng: random.Random, space: SearchSpace) -> None:
    i = rng.randrange(len(policy))
    policy[i] = mut_predicate(rng, space, policy[i])


def _mut_action(policy: Policy, rng: random.Random, space: SearchSpace) -> None:
    if space.n_actions < 2:
        return
    i = rng.randrange(len(policy) + 1)  # the last slot is the fallback
    current = policy.fallback if i == len(policy) else policy[i].action
    action = rng.choice([a for a in range(space.n_actions) if a != current])
    if i == len(policy):
        policy.fallback = action
    else:
        policy[i] = Rule(policy[i].predicates, action)


def _add_rule(policy: Policy, rng: random.Random, space: SearchSpace) -> None:
    if space.n_rules is not None:  # exact count: a new rule replaces an old one
        del policy[rng.randrange(len(policy))]
    policy.insert(rng.randint(0, len(policy)), random_rule(rng, space))


def _remove_rule(policy: Policy, rng: random.Random, space: SearchSpace) -> None:
    del policy[rng.randrange(len(policy))]


def _add_predicate(policy: Policy, rng: random.Random, space: SearchSpace) -> None:
    i = rng.choice([i for i, r in enumerate(policy) if len(r.predicates) < space.max_predicates])
    rule = policy[i]
    policy[i] = Rule((*rule.predicates, random_predicate(rng, space)), rule.action)


def _drop_predicate(policy: Policy, rng: random.Random, space: SearchSpace) -> None:
    i = rng.choice([i for i, r in enumerate(policy) if len(r.predicates) > 1])
    preds = list(policy[i].predicates)
    del preds[rng.randrange(len(preds))]
    policy[i] = Rule(tuple(preds), policy[i].action)


_MUTATORS = {
    "predicate": _mut_predicate,
    "action": _mut_action,
    "add_rule": _add_rule,
    "remove_rule": _remove_rule,
    "add_predicate": _add_predicate,
    "drop_predicate": _drop_predicate,
}


def crossover(
    ind1: Policy, ind2: Policy, rng: random.Random, space: SearchSpace
) -> tuple[Policy, Policy]:
    """One-point rule-segment crossover, in place: ``ind1[:c] + ind2[c:]`` and back.

    With an exact rule count both parents are cut at the same point, so both children
    keep it; otherwise each parent is cut at its own point and the children are capped at
    ``max_rules``. A child takes the fallback of the parent that gives its tail.

    Example:
        >>> space = SearchSpace(thresholds=((0.0, 1.0),), n_actions=2, n_rules=3)
        >>> rng = random.Random(2)
        >>> a, b = random_policy(rng, space), random_policy(rng, space)
        >>> c1, c2 = crossover(a, b, rng, space)
        >>> len(c1), len(c2)
        (3, 3)
    """
    rules1, rules2 = list(ind1), list(ind2)
    if space.n_rules is not None:
        cut1 = cut2 = rng.randint(0, len(rules1))
    else:
        cut1, cut2 = rng.randint(1, len(rules1)), rng.randint(0, len(rules2) - 1)
    child1 = rules1[:cut1] + rules2[cut2:]
    child2 = rules2[:cut2] + rules1[cut1:]
    fallback1, fallback2 = ind2.fallback, ind1.fallback
    ind1[:] = child1[: space.max_rules] or rules1[:1]
    ind2[:] = child2[: space.max_rules] or rules2[:1]
    ind1.fallback, ind2.fallback = fallback1, fallback2
    del ind1.fitness.values
    del ind2.fitness.values
    return ind1, ind2
