"""Pruning: a policy without the predicates its validation episodes do not need."""

from __future__ import annotations

from ..language.policy import Policy
from ..language.verify import simplify


def prune(policy: Policy, toolbox, validation: float) -> tuple[Policy, float]:
    """``policy`` without the predicates it does not need on the validation episodes.

    One pass over the predicates, in order: each in turn goes (a rule of one predicate
    goes whole) if the policy without it has a validation mean no lower than the
    policy's own ``validation`` mean, so the pass costs one validation per predicate
    (on LunarLander-v3, 200 episodes each), not one per candidate and removal. A rule
    that tells apart no validation state, or a second predicate that never decides,
    goes: CartPole-v1 searches that stop at their target on a policy of three
    predicates end at two, still 500 on every test episode. A choice made on
    validation episodes only; the one that is kept is returned with its mean.

    Example:
        >>> from basil_gp import make_toolbox, parse, unparse
        >>> tb = make_toolbox("CartPole-v1", seed=0, validation_episodes=50)
        >>> p = parse("if s[1] < -0.4 and s[2] < 0.2 then 1 elif s[2] > 0.02 then 1 else 0")
        >>> smaller, mean = prune(p, tb, float(tb.validate([p])[0]))
        >>> print(unparse(smaller), end="")
        if s[1] < -0.4 then 1
        elif s[2] > 0.02 then 1
        else 0
        >>> mean
        500.0
    """
    current, position = policy, 0  # position: of the predicate, counted over all rules
    while position < current.complexity and current.complexity > 1:
        i, k = _locate(current, position)
        if len(current) == 1 and len(current[i].predicates) == 1:
            break  # the last predicate of the last rule stays
        candidate = _without(current, i, k)
        mean = float(toolbox.validate([candidate])[0])
        if mean >= validation:
            # what the dropped predicate leaves for simplify goes too (no action
            # changes); the next predicate has moved into this position
            current, validation = simplify(candidate, toolbox.spec), mean
        else:
            position += 1
    return current, validation


def _locate(policy: Policy, position: int) -> tuple[int, int]:
    """``(rule, predicate)`` of the predicate at ``position``, counted over all rules."""
    for i, rule in enumerate(policy):
        if position < len(rule.predicates):
            return i, position
        position -= len(rule.predicates)
    raise IndexError(position)


def _without(policy: Policy, i: int, k: int) -> Policy:
    """``policy`` without predicate ``k`` of rule ``i`` (without the rule if it was the
    rule's only one)."""
    rules = list(policy)
    rule = rules[i]
    predicates = rule.predicates[:k] + rule.predicates[k + 1 :]
    if predicates:
        rules[i] = type(rule)(predicates, rule.action)
    else:
        del rules[i]
    return Policy(rules, policy.fallback)
