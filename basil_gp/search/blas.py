"""The search's matrix products on one BLAS thread, so that a seed gives the same bits
whatever the machine's core count.

A BLAS library splits a large product over its threads, one per core by default, and
how it splits it changes the rounding: on two cores a surrogate's ``(m * v) @ m.T``
differs in its last bits from the one-thread product. The edits and the one-rule
insertions rank thousands of near-equal candidates by such products, so a tie that
breaks the other way sends the whole search elsewhere (LunarLander-v3 seed 1 from
scratch: 169.51 with two BLAS threads, 150.20 with one). One thread also leaves the
cores to the evaluation's worker processes.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any, TypeVar

F = TypeVar("F", bound=Callable[..., Any])


@functools.cache
def _controller() -> Any:
    from threadpoolctl import ThreadpoolController

    return ThreadpoolController()  # the BLAS libraries loaded now (NumPy's among them)


def one_blas_thread(func: F) -> F:
    """Decorator: ``func`` runs with BLAS limited to one thread, the caller's setting
    restored after it.

    Example:
        >>> from threadpoolctl import threadpool_info
        >>> @one_blas_thread
        ... def threads():
        ...     return {lib["num_threads"] for lib in threadpool_info()
        ...             if lib["user_api"] == "blas"}
        >>> threads() <= {1}
        True
    """

    @functools.wraps(func)
    def limited(*args: Any, **kwargs: Any) -> Any:
        with _controller().limit(limits=1, user_api="blas"):
            return func(*args, **kwargs)

    return limited  # type: ignore[return-value]
