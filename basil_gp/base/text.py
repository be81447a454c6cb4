"""Small text helpers shared by the modules that print reports."""

from __future__ import annotations


def plural(n: int, word: str) -> str:
    """``n`` and ``word``, with an ``s`` unless ``n`` is 1.

    Example:
        >>> plural(1, "rule"), plural(3, "rule"), plural(0, "seed")
        ('1 rule', '3 rules', '0 seeds')
    """
    return f"{n} {word}" if n == 1 else f"{n} {word}s"
