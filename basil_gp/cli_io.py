"""Reading user files for the faces (CLI, runner), with errors that name the problem."""

from __future__ import annotations

from pathlib import Path

from .errors import BasilError


class UsageError(BasilError):
    """A command line that cannot run (missing file, bad option value).

    ``basil`` prints its message on stderr and exits with status 2.

    Example:
        >>> read_policy_text("no-such-file.basil")
        Traceback (most recent call last):
        ...
        basil_gp.cli_io.UsageError: no such file: no-such-file.basil
    """


def read_policy_text(path: str | Path) -> str:
    """The text of a policy file, or a :class:`UsageError` that names the problem.

    Example:
        >>> import tempfile
        >>> folder = Path(tempfile.mkdtemp())
        >>> _ = (folder / "p.basil").write_text("if s[0] > 0 then 1 else 0\\n")
        >>> read_policy_text(folder / "p.basil")
        'if s[0] > 0 then 1 else 0\\n'
        >>> read_policy_text(folder)  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        basil_gp.cli_io.UsageError: ... is a directory, not a policy file
    """
    file = Path(path)
    try:
        return file.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise UsageError(f"no such file: {path}") from None
    except IsADirectoryError:
        raise UsageError(f"{path} is a directory, not a policy file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise UsageError(f"cannot read {path}: {exc}") from None
