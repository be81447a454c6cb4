"""The exceptions basil-gp raises: one root, mixed with the builtin each resembles."""

from __future__ import annotations


class BasilError(Exception):
    """Root of every error basil-gp raises on purpose.

    Example:
        >>> from basil_gp import get_task
        >>> try:
        ...     get_task("CartPole-v9")
        ... except BasilError as err:
        ...     print(type(err).__name__, isinstance(err, ValueError))
        TaskError True
    """


class PolicySyntaxError(BasilError, ValueError):
    """Policy text that does not follow the grammar.

    Attributes:
        line: 1-based line of the error.
        column: 1-based column of the error.
        reason: what is wrong, in words.
        hint: how to fix it, in words (may be empty).
        source_line: the offending line of text.

    Example:
        >>> from basil_gp import parse
        >>> try:
        ...     parse("if s[0] >= 1 then 1 else 0")
        ... except PolicySyntaxError as err:
        ...     print(err.line, err.column, err.reason)
        ...     print(err)
        1 9 unsupported operator '>='
        line 1, column 9: unsupported operator '>='
            if s[0] >= 1 then 1 else 0
                    ^
        only '<' and '>' exist in the policy language (no '>=', '<=', '==' or '!=')
    """

    def __init__(self, reason: str, *, line: int, column: int, source_line: str, hint: str = ""):
        self.reason = reason
        self.line = line
        self.column = column
        self.source_line = source_line
        self.hint = hint
        super().__init__(self._render())

    def _render(self) -> str:
        shown, offset = _window(self.source_line, self.column - 1)
        caret = " " * offset + "^"
        text = (
            f"line {self.line}, column {self.column}: {self.reason}\n"
            f"    {shown}\n"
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


def _window(line: str, index: int, width: int = 76) -> tuple[str, int]:
    """At most ``width`` characters of ``line`` around ``index``, and its offset there.

    Example:
        >>> _window("x" * 200, 150, width=20)
        ('...xxxxxxxxxxxxxxxxxxxx...', 13)
    """
    if len(line) <= width:
        return line, index
    start = max(0, min(index - width // 2, len(line) - width))
    shown = line[start : start + width]
    prefix = "..." if start > 0 else ""
    suffix = "..." if start + width < len(line) else ""
    return prefix + shown + suffix, index - start + len(prefix)


def _rebuild_syntax_error(reason, line, column, source_line, hint):
    return PolicySyntaxError(reason, line=line, column=column, source_line=source_line, hint=hint)


class PolicyTaskError(BasilError, ValueError):
    """A policy that does not fit a task (a dimension or an action out of range).

    Example:
        >>> from basil_gp import parse
        >>> parse("if s[0] > 0 then 5 else 0", task="CartPole-v1")
        Traceback (most recent call last):
        ...
        basil_gp.PolicyTaskError: rule 1 picks action 5, but CartPole-v1 has actions 0 to 1
    """


class TaskError(BasilError, ValueError):
    """A task that basil-gp cannot evaluate: unknown id or unsupported spaces.

    Example:
        >>> from basil_gp import get_task
        >>> get_task("CartPole-v9")
        Traceback (most recent call last):
        ...
        basil_gp.TaskError: unknown task id 'CartPole-v9'. Did you mean 'CartPole-v1', ...
    """


class ConfigError(BasilError, ValueError):
    """A configuration key or value that is not allowed.

    Example:
        >>> from basil_gp import make_toolbox
        >>> make_toolbox("CartPole-v1", max_rule=3)
        Traceback (most recent call last):
        ...
        basil_gp.ConfigError: unknown setting(s) max_rule; allowed: ...
    """


class MissingExtraError(BasilError, ImportError):
    """An optional dependency that is not installed; the message says what to install.

    Raised by rendering (the ``render`` extra) and by Dask (the ``dask`` extra); being an
    ``ImportError`` too, ``except ImportError`` catches it.

    Example:
        >>> err = MissingExtraError('running on Dask needs: pip install "basil-gp[dask]"')
        >>> isinstance(err, ImportError), isinstance(err, BasilError)
        (True, True)
    """


class UsageError(BasilError):
    """A command line that cannot run (missing file, bad option value).

    ``basil`` prints its message on stderr and exits with status 2.

    Example:
        >>> raise UsageError("no such file: no-such-file.basil")
        Traceback (most recent call last):
        ...
        basil_gp.base.errors.UsageError: no such file: no-such-file.basil
    """


# The public errors print as ``basil_gp.TaskError`` (where users catch them), not under
# this module's path.
for _error in (BasilError, PolicySyntaxError, PolicyTaskError, TaskError, ConfigError,
               MissingExtraError):
    _error.__module__ = "basil_gp"
