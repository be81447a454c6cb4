"""Policies as shippable text: dependency-free Python, a JSON document, Markdown.

Example:
    >>> from basil_gp import export, parse
    >>> p = parse("if pole_angle > 0 then push_right else push_left", task="CartPole-v1")
    >>> print(export.to_markdown(p, "CartPole-v1"))
    1. If `pole_angle > 0.0`, then **push_right**.
    2. Otherwise, **push_left**.
"""

from __future__ import annotations

import json

from ..base.errors import BasilError
from ..base.tasks import TaskSpec, get_task
from .policy import Policy, Predicate, Rule
from .syntax import format_number, predicate_text, unparse

JSON_FORMAT = "basil-gp policy"
JSON_SCHEMA = """\
{
  "format": "basil-gp policy",   # fixed marker
  "version": 1,
  "env": "CartPole-v1" | null,    # the task, when known
  "text": "if s[2] > ... else 0\\n",  # the canonical policy text
  "rules": [                      # the same policy, structured; first match wins
    {"predicates": [{"dim": 2, "op": ">", "threshold": -0.02,
                     "variable": "pole_angle"}],          # variable: name, when known
     "action": 1, "action_name": "push_right"}
  ],
  "fallback": 0, "fallback_name": "push_left"
}"""


def to_python(policy: Policy, task: str | TaskSpec | None = None) -> str:
    """A dependency-free Python module with ``act(obs) -> int``.

    Comparisons widen each observation to a Python float, exactly as the engine does, so
    ``act`` picks the policy's action on every state.

    Example:
        >>> from basil_gp import parse
        >>> source = to_python(parse("if s[2] > -0.02 and s[3] > -0.3 then 1 else 0"))
        >>> namespace = {}
        >>> exec(source, namespace)
        >>> namespace["act"]([0.0, 0.0, 0.1, 0.0]), namespace["act"]([0.0, 0.0, -0.1, 0.0])
        (1, 0)
    """
    spec = get_task(task) if task is not None else None
    header = f" for {spec.id}" if spec else ""
    lines = [
        f'"""A rule-list policy{header}, exported by basil-gp.',
        "",
        *unparse(policy, spec, names=spec is not None).splitlines(),
        '"""',
        "",
        "",
        "def act(obs) -> int:",
        '    """The action for observation ``obs`` (a sequence of numbers)."""',
    ]
    for rule in policy:
        cond = " and ".join(
            f"float(obs[{p.dim}]) {p.op} {format_number(p.threshold)}" for p in rule.predicates
        )
        comment = f"  # {spec.action_name(rule.action)}" if spec else ""
        lines.append(f"    if {cond}:")
        lines.append(f"        return {rule.action}{comment}")
    comment = f"  # {spec.action_name(policy.fallback)}" if spec else ""
    lines.append(f"    return {policy.fallback}{comment}")
    return "\n".join(lines) + "\n"


def to_json(policy: Policy, task: str | TaskSpec | None = None) -> str:
    """The policy as a JSON document (schema: :data:`JSON_SCHEMA`).

    Example:
        >>> from basil_gp import parse
        >>> p = parse("if s[0] > 0.5 then 1 else 0")
        >>> from_json(to_json(p, "CartPole-v1")) == p
        True
    """
    spec = get_task(task) if task is not None else None
    doc = {
        "format": JSON_FORMAT,
        "version": 1,
        "env": spec.id if spec else None,
        "text": unparse(policy),
        "rules": [
            {
                "predicates": [
                    {
                        "dim": p.dim,
                        "op": p.op,
                        "threshold": p.threshold,
                        **({"variable": spec.variable_name(p.dim)} if spec else {}),
                    }
                    for p in rule.predicates
                ],
                "action": rule.action,
                **({"action_name": spec.action_name(rule.action)} if spec else {}),
            }
            for rule in policy
        ],
        "fallback": policy.fallback,
        **({"fallback_name": spec.action_name(policy.fallback)} if spec else {}),
    }
    return json.dumps(doc, indent=2) + "\n"


def from_json(text: str) -> Policy:
    """The policy of a document written by :func:`to_json`.

    Raises:
        BasilError: the text is not such a document.

    Example:
        >>> from basil_gp import parse, unparse
        >>> text = to_json(parse("if s[2] > 0 then 1 else 0"), "CartPole-v1")
        >>> print(unparse(from_json(text)), end="")
        if s[2] > 0.0 then 1
        else 0
        >>> from_json('{"format": "something else"}')
        Traceback (most recent call last):
        ...
        basil_gp.BasilError: not a basil-gp policy document: 'format' is not ...
    """
    try:
        doc = json.loads(text)
        if doc.get("format") != JSON_FORMAT:
            raise ValueError(f"'format' is not {JSON_FORMAT!r}")
        rules = [
            Rule(
                tuple(
                    Predicate(int(p["dim"]), p["op"], float(p["threshold"]))
                    for p in r["predicates"]
                ),
                int(r["action"]),
            )
            for r in doc["rules"]
        ]
        return Policy(rules, fallback=int(doc["fallback"]))
    except (ValueError, KeyError, TypeError, AttributeError) as exc:
        raise BasilError(f"not a basil-gp policy document: {exc}") from None


def to_markdown(policy: Policy, task: str | TaskSpec | None = None) -> str:
    """The rule list as a numbered Markdown list with variable and action names.

    Example:
        >>> from basil_gp import parse
        >>> print(to_markdown(parse("if s[2] > 0 then 1 else 0"), "CartPole-v1"), end="")
        1. If `pole_angle > 0.0`, then **push_right**.
        2. Otherwise, **push_left**.
    """
    spec = get_task(task) if task is not None else None

    def act(action):
        return spec.action_name(action) if spec else str(action)

    lines = []
    for i, rule in enumerate(policy, start=1):
        cond = " and ".join(f"`{predicate_text(p, spec)}`" for p in rule.predicates)
        lines.append(f"{i}. If {cond}, then **{act(rule.action)}**.")
    lines.append(f"{len(policy) + 1}. Otherwise, **{act(policy.fallback)}**.")
    return "\n".join(lines) + "\n"
