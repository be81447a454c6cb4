"""Reading user files for the faces (CLI, runner), with errors that name the problem."""

from __future__ import annotations

from pathlib import Path

from .errors import BasilError


class UsageError(BasilError):
    """A command line that cannot run (missing file, bad option value)."""


def read_policy_text(path: str | Path) -> str:
    """The text of a policy file, or a :class:`UsageError` that names the problem."""
    file = Path(path)
    try:
        return file.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise UsageError(f"no such file: {path}") from None
    except IsADirectoryError:
        raise UsageError(f"{path} is a directory, not a policy file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise UsageError(f"cannot read {path}: {exc}") from None
