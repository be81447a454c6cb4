"""MountainCar as a vectorised NumPy kernel, bit for bit Gymnasium's ``MountainCarEnv``.

``math.cos`` (what Gymnasium calls) and ``np.cos`` on float64 arrays both call the C
library's ``cos`` here and agree bit for bit (see :mod:`basil_gp.engine.exact`).
"""

from __future__ import annotations

import numpy as np

from .exact import exact_math

# The constants exactly as MountainCarEnv.__init__ sets them.
MIN_POSITION = -1.2
MAX_POSITION = 0.6
MAX_SPEED = 0.07
GOAL_POSITION = 0.5
GOAL_VELOCITY = 0
FORCE = 0.001
GRAVITY = 0.0025


class MountainCarKernel:
    """``MountainCar-v0`` for ``n`` environments at once.

    State rows: position, velocity (float64). Reward -1 on every step, so the return is
    minus the episode length.

    Example:
        >>> k = MountainCarKernel(capacity=1)
        >>> state = np.array([[-0.5], [0.0]]); obs = np.empty((2, 1), np.float32)
        >>> term = np.empty(1, bool)
        >>> k.step(state, k.action_values()[[2]], obs, term)
        >>> obs[:, 0].tolist(), term.tolist()
        ([-0.49917683005332947, 0.0008231570245698094], [False])
    """

    entry_point = "gymnasium.envs.classic_control.mountain_car:MountainCarEnv"
    n_state = 2
    obs_dim = 2
    n_actions = 3

    def __init__(self, capacity: int):
        self._buf = np.empty((1, capacity))
        self._flag = np.empty(capacity, dtype=bool)
        self._cos = exact_math().math_cos
        self._bound: tuple[np.ndarray, ...] | None = None  # the arrays the views were made for

    @staticmethod
    def action_values() -> np.ndarray:
        """``(action - 1) * force`` of each action, as ``step`` computes it."""
        return np.array([(a - 1) * FORCE for a in range(3)])

    @staticmethod
    def load(raw_state: np.ndarray) -> np.ndarray:
        """Kernel state ``[2, E]`` from the unwrapped ``state`` of each start."""
        return np.ascontiguousarray(raw_state, dtype=np.float64)

    @staticmethod
    def returns(lengths: np.ndarray, terminated: np.ndarray) -> np.ndarray:
        """Undiscounted returns from episode lengths."""
        return -lengths.astype(np.float64)

    def step(self, s: np.ndarray, push: np.ndarray, obs: np.ndarray, term: np.ndarray) -> None:
        """Advance every environment one step in place; write observations and ends."""
        if self._bound is None or any(a is not b for a, b in zip(self._bound, (s, obs, term))):
            n = s.shape[1]
            self._views = (s[0], s[1], self._buf[0, :n], self._flag[:n])
            self._bound = (s, obs, term)
        position, velocity, t1, flag = self._views
        # velocity += (action - 1) * force + math.cos(3 * position) * (-gravity)
        np.multiply(_THREE, position, t1)
        self._cos(t1, t1)
        np.multiply(t1, _MINUS_GRAVITY, t1)
        np.add(push, t1, t1)
        np.add(velocity, t1, velocity)
        np.clip(velocity, _MIN_SPEED, _MAX_SPEED, out=velocity)
        np.add(position, velocity, position)
        np.clip(position, _MIN_POSITION, _MAX_POSITION, out=position)
        # if position == min_position and velocity < 0: velocity = 0
        np.equal(position, _MIN_POSITION, term)
        np.less(velocity, _ZERO, flag)
        np.logical_and(term, flag, flag)
        np.copyto(velocity, _ZERO, where=flag)
        # terminated: position >= goal_position and velocity >= goal_velocity
        np.greater_equal(position, _GOAL_POSITION, term)
        np.greater_equal(velocity, _GOAL_VELOCITY, flag)
        np.logical_and(term, flag, term)
        obs[...] = s


# 0-d float64 arrays: NumPy takes them faster than Python numbers, with the same values.
_THREE, _MINUS_GRAVITY, _ZERO = np.array(3.0), np.array(-GRAVITY), np.array(0.0)
_MIN_SPEED, _MAX_SPEED = np.array(-MAX_SPEED), np.array(MAX_SPEED)
_MIN_POSITION, _MAX_POSITION = np.array(MIN_POSITION), np.array(MAX_POSITION)
_GOAL_POSITION, _GOAL_VELOCITY = np.array(GOAL_POSITION), np.array(float(GOAL_VELOCITY))
