"""The policy language: the data model, its text (parser and printer), the verifier and
the exporters. It knows nothing of Gymnasium's stepping, the search or the terminal.

Example:
    >>> from basil_gp.language import parse, unparse
    >>> print(unparse(parse("if s[2] > 0 and s[3] > -0.3 then 1 else 0")), end="")
    if s[2] > 0.0 and s[3] > -0.3 then 1
    else 0
"""

from .policy import Policy, PolicyFitness, Predicate, Rule, complexity, n_rules
from .syntax import format_number, grammar_path, parse, unparse

__all__ = [
    "Policy",
    "PolicyFitness",
    "Predicate",
    "Rule",
    "complexity",
    "format_number",
    "grammar_path",
    "n_rules",
    "parse",
    "unparse",
]
