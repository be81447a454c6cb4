"""The element-wise math the kernels use, checked against Gymnasium's scalar calls.

Gymnasium's classic-control environments compute on Python floats and NumPy scalars:
``np.sin``/``np.cos`` of a float64 scalar (CartPole, Acrobot), ``math.cos``
(MountainCar) and ``x ** 2`` of a float64 scalar (Acrobot), which is the C library's
``pow(x, 2)`` and not always ``x * x``. The kernels need the same bits on arrays.
:func:`exact_math` compares the array functions with those scalar calls once per
process on 20,000 values and, for any that differ, substitutes a (slow but exact)
element-by-element scalar loop, so the kernels stay exact on any machine.
"""

from __future__ import annotations

import functools
import math
from types import SimpleNamespace

import numpy as np


def _pow2(x, out):
    return np.float_power(x, 2.0, out=out)


def _scalar_loop(f):
    def apply(x, out):
        out[...] = [f(np.float64(v)) for v in x]
        return out

    return apply


def _sample() -> np.ndarray:
    rng = np.random.default_rng(12345)
    return np.concatenate(
        [rng.uniform(-30, 30, 8_000), rng.normal(0, 1, 8_000), rng.uniform(-0.3, 0.3, 4_000)]
    )


@functools.lru_cache(maxsize=1)
def check_exact_math() -> dict[str, bool]:
    """Which array functions give the scalar calls' bits on this machine.

    Example:
        >>> sorted(check_exact_math())
        ['cos', 'math_cos', 'pow2', 'sin']
    """
    x = _sample()

    def same(array_f, scalar_f) -> bool:
        return bool((array_f(x, np.empty_like(x)) == [scalar_f(np.float64(v)) for v in x]).all())

    return {
        "pow2": same(_pow2, lambda v: v**2),
        "sin": same(np.sin, np.sin),
        "cos": same(np.cos, np.cos),
        "math_cos": same(np.cos, math.cos),
    }


@functools.lru_cache(maxsize=1)
def exact_math() -> SimpleNamespace:
    """``pow2``, ``sin``, ``cos`` (NumPy scalar semantics) and ``math_cos`` as ``f(x, out)``.

    Example:
        >>> m = exact_math()
        >>> x = np.array([0.5]); float(m.cos(x, out=np.empty(1))[0]) == float(np.cos(0.5))
        True
    """
    ok = check_exact_math()
    return SimpleNamespace(
        pow2=_pow2 if ok["pow2"] else _scalar_loop(lambda v: v**2),
        sin=np.sin if ok["sin"] else _scalar_loop(np.sin),
        cos=np.cos if ok["cos"] else _scalar_loop(np.cos),
        math_cos=np.cos if ok["math_cos"] else _scalar_loop(math.cos),
    )
