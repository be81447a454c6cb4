"""The exceptions basil-gp raises: one root, mixed with the builtin each resembles."""

from __future__ import annotations


class BasilError(Exception):
    """Root of every error basil-gp raises on purpose."""


class PolicySyntaxError(BasilError, ValueError):
    """Policy text that does not follow the grammar.

    Attributes:
        line: 1-based line of the error.
        column: 1-based column of the error.
        reason: what is wrong, in words.
        hint: how to fix it, in words (may be empty).
        source_line: the offending line of text.
    """

    def __init__(self, reason: str, *, line: int, column: int, source_line: str, hint: str = ""):
        self.reason = reason
        self.line = line
        self.column = column
        self.source_line = source_line
        self.hint = hint
        super().__init__(self._render())

    def _render(self) -> str:
        caret = " " * (self.column - 1) + "^"
        text = (
            f"line {self.line}, column {self.column}: {self.reason}\n"
            f"    {self.source_line}\n"
            f"    {caret}"
        )
        if self.hint:
            text += f"\n{self.hint}"
        return text

    def __reduce__(self):
        return (
            _rebuild_syntax_error,
            (self.reason, self.line, self.column, self.source_line, self.hint),
        )


def _rebuild_syntax_error(reason, line, column, source_line, hint):
    return PolicySyntaxError(reason, line=line, column=column, source_line=source_line, hint=hint)


class PolicyTaskError(BasilError, ValueError):
    """A policy that does not fit a task (a dimension or an action out of range)."""


class TaskError(BasilError, ValueError):
    """A task that basil-gp cannot evaluate: unknown id or unsupported spaces."""


class ConfigError(BasilError, ValueError):
    """A configuration key or value that is not allowed."""
