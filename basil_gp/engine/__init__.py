"""Batched, Gymnasium-exact evaluation of rule-list policies.

Example:
    >>> from basil_gp.language.policy import Policy, Predicate, Rule
    >>> p = Policy([Rule((Predicate(2, ">", 0.0),), 1)], fallback=0)
    >>> evaluate([p], "CartPole-v1", episodes=2)
    array([[41., 51.]])
"""

from .arrays import CompiledPolicies, PolicyBatch, compile_policies
from .rollouts import BranchValues, Evaluation, branch_values, evaluate

__all__ = [
    "BranchValues",
    "CompiledPolicies",
    "Evaluation",
    "PolicyBatch",
    "branch_values",
    "compile_policies",
    "evaluate",
]
