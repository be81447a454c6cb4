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
        n = s.shape[1]
        position, velocity = s
        t1 = self._buf[0, :n]
        flag = self._flag[:n]
        # velocity += (action - 1) * force + math.cos(3 * position) * (-gravity)
        np.multiply(3, position, out=t1)
        self._cos(t1, out=t1)
        np.multiply(t1, -GRAVITY, out=t1)
        np.add(push, t1, out=t1)
        np.add(velocity, t1, out=velocity)
        np.clip(velocity, -MAX_SPEED, MAX_SPEED, out=velocity)
        np.add(position, velocity, out=position)
        np.clip(position, MIN_POSITION, MAX_POSITION, out=position)
        # if position == min_position and velocity < 0: velocity = 0
        np.equal(position, MIN_POSITION, out=term)
        np.less(velocity, 0, out=flag)
        np.logical_and(term, flag, out=flag)
        np.copyto(velocity, 0.0, where=flag)
        # terminated: position >= goal_position and velocity >= goal_velocity
        np.greater_equal(position, GOAL_POSITION, out=term)
        np.greater_equal(velocity, GOAL_VELOCITY, out=flag)
        np.logical_and(term, flag, out=term)
        obs[...] = s
