"""Argument checks shared by the modules: one wording for every integer setting."""

from __future__ import annotations

import operator


def check_int(
    value: object,
    name: str,
    *,
    minimum: int | None = 1,
    error: type[Exception] = ValueError,
) -> int:
    """``value`` as an int if it is a whole number of at least ``minimum``, else ``error``.

    A bool is refused; NumPy integers are accepted. ``minimum=None`` checks the type only.

    Args:
        value: the value to check.
        name: the setting's name, as the message shows it.
        minimum: the smallest value allowed, or None for none.
        error: the exception class to raise.

    Returns:
        The value as a plain ``int``.

    Raises:
        error: ``value`` is not a whole number, or is below ``minimum``.

    Example:
        >>> check_int(3, "workers")
        3
        >>> check_int(0, "workers")
        Traceback (most recent call last):
        ...
        ValueError: workers must be an integer >= 1, got 0
        >>> check_int(True, "retries", minimum=0, error=TypeError)
        Traceback (most recent call last):
        ...
        TypeError: retries must be an integer >= 0, got True
    """
    if not isinstance(value, bool):
        try:
            number = operator.index(value)  # type: ignore[arg-type]
        except TypeError:
            pass
        else:
            if minimum is None or number >= minimum:
                return number
    bound = "" if minimum is None else f" >= {minimum}"
    raise error(f"{name} must be an integer{bound}, got {value!r}")
