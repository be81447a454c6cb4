"""Start states of the native kernels, taken from the real Gymnasium environment.

Episode ``i`` of an evaluation with seed ``S`` starts from ``env.reset(seed=S + i)``; the
kernels copy that state (``env.unwrapped.state``) and the observation ``reset`` returned,
so their episodes start exactly where Gymnasium's would.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence

import numpy as np


@functools.lru_cache(maxsize=16)
def _env(task_id: str):
    import gymnasium as gym

    return gym.make(task_id)


@functools.lru_cache(maxsize=1 << 16)
def _start(task_id: str, seed: int) -> tuple[np.ndarray, np.ndarray]:
    # The unwrapped env's own reset: gym.make's wrappers (the time limit, the order and
    # passive checks) leave a native task's state and observation as they are
    env = _env(task_id).unwrapped
    obs, _ = env.reset(seed=seed)
    state = np.array(env.state, dtype=np.float64)
    obs = np.array(obs)
    state.flags.writeable = obs.flags.writeable = False
    return state, obs


def start_states(task_id: str, seeds: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
    """``(state [S, E] float64, obs [D, E])`` of ``reset(seed=s)`` for each seed.

    The state is the unwrapped environment's ``state`` widened to float64 (exact); the
    observation keeps the dtype Gymnasium returned.

    Example:
        >>> state, obs = start_states("CartPole-v1", [0, 1])
        >>> state.shape, obs.shape, obs.dtype.name
        ((4, 2), (4, 2), 'float32')
    """
    return _stacked(task_id, tuple(int(s) for s in seeds))


# A search validates on the same seeds every generation: their stacked states are kept.
@functools.lru_cache(maxsize=8)
def _stacked(task_id: str, seeds: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
    pairs = [_start(task_id, s) for s in seeds]
    if not pairs:
        state, obs = _start(task_id, 0)
        state, obs = np.empty((state.shape[0], 0)), np.empty((obs.shape[0], 0), obs.dtype)
    else:
        state = np.stack([p[0] for p in pairs], axis=1)
        obs = np.stack([p[1] for p in pairs], axis=1)
    state.flags.writeable = obs.flags.writeable = False
    return state, obs


def forget() -> None:
    """Drop every start state made so far, and the paths the compiled kernels keep for
    the next policy run alone, as a fresh process has none: a benchmark that runs
    searches or evaluations one after another in one process calls it between them, so
    each pays its own Gymnasium resets and steps.

    Example:
        >>> _ = start_states("CartPole-v1", [0])
        >>> forget()
        >>> _start.cache_info().currsize, _stacked.cache_info().currsize
        (0, 0)
    """
    from .numba_kernels import forget_paths

    _start.cache_clear()
    _stacked.cache_clear()
    forget_paths()
