"""A Griffe extension for the API pages: docstrings as the site renders them.

The docstrings follow Google style with two habits the doctests and plain ``help()`` are
happy with but Griffe's Google parser reads otherwise:

- ``Example:`` (singular) heads the examples: Griffe knows only ``Examples:`` and would
  render the doctest as prose.
- Sphinx roles (``:func:`basil_gp.language.verify```) name other objects: they become links to
  those objects' entries where the site has one (``~`` keeps the last name only,
  ``text <target>`` shows text), and are code otherwise.
"""

from __future__ import annotations

import re
from typing import Any

import griffe

_EXAMPLE = re.compile(r"^(?P<indent>[ \t]*)Example:[ \t]*$", re.MULTILINE)
_ROLE = re.compile(r":(?:py:)?(?:func|meth|class|mod|attr|data|obj|exc|const):`(?P<body>[^`]+)`")


def _role(match: re.Match) -> str:
    body = match.group("body").strip()
    shown = re.match(r"(?P<text>.+?)\s*<(?P<target>[^>]+)>$", body)
    if shown:
        text, target = shown.group("text"), shown.group("target")
    elif body.startswith("~"):
        target = body[1:]
        text = target.rsplit(".", 1)[-1]
    else:
        text = target = body
    if target.startswith("basil_gp."):  # a link where the target has an entry, else code
        return f'<autoref identifier="{target}" optional><code>{text}</code></autoref>'
    return f"`{text}`"


def fix_docstring(text: str) -> str:
    """``text`` with ``Examples:`` headings and Sphinx roles as Markdown.

    Example:
        >>> fix_docstring("Uses :mod:`json`.\\n\\nExample:\\n    >>> 1\\n    1")
        'Uses `json`.\\n\\nExamples:\\n    >>> 1\\n    1'
    """
    text = _EXAMPLE.sub(r"\g<indent>Examples:", text)
    return _ROLE.sub(_role, text)


class BasilDocstrings(griffe.Extension):
    """Rewrite every docstring with :func:`fix_docstring` as Griffe loads it."""

    def on_instance(self, *, obj: griffe.Object, **kwargs: Any) -> None:
        if obj.docstring is not None:
            obj.docstring.value = fix_docstring(obj.docstring.value)
