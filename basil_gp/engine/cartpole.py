"""CartPole as a vectorised NumPy kernel, bit for bit Gymnasium's ``CartPoleEnv``.

Every operation of ``CartPoleEnv.step`` (Gymnasium 1.x, Euler integrator) is applied in
the same order to whole float64 arrays, one per state variable; ``np.sin``/``np.cos``
give the same bits on arrays as on the scalars Gymnasium uses (see
:mod:`basil_gp.engine.exact`).
"""

from __future__ import annotations

import math

import numpy as np

from .exact import exact_math

# The constants exactly as CartPoleEnv.__init__ computes them.
GRAVITY = 9.8
MASSCART = 1.0
MASSPOLE = 0.1
TOTAL_MASS = MASSPOLE + MASSCART
LENGTH = 0.5
POLEMASS_LENGTH = MASSPOLE * LENGTH
FORCE_MAG = 10.0
TAU = 0.02
THETA_THRESHOLD = 12 * 2 * math.pi / 360
X_THRESHOLD = 2.4


class CartPoleKernel:
    """``CartPole-v1`` (and ``-v0``) for ``n`` environments at once.

    State rows: x, x_dot, theta, theta_dot (float64). Reward 1 on every step, the last
    included, so the return is the episode length.

    Example:
        >>> k = CartPoleKernel(capacity=2)
        >>> state = np.zeros((4, 2)); obs = np.empty((4, 2), np.float32)
        >>> term = np.empty(2, bool)
        >>> k.step(state, k.action_values()[[0, 1]], obs, term)
        >>> obs[1].tolist(), term.tolist()
        ([-0.19512194395065308, 0.19512194395065308], [False, False])
    """

    entry_point = "gymnasium.envs.classic_control.cartpole:CartPoleEnv"
    n_state = 4
    obs_dim = 4
    n_actions = 2

    def __init__(self, capacity: int):
        self._buf = np.empty((6, capacity))
        self._flag = np.empty(capacity, dtype=bool)
        m = exact_math()
        self._sin, self._cos = m.sin, m.cos

    @staticmethod
    def action_values() -> np.ndarray:
        """The force of each action, as ``step`` picks it."""
        return np.array([FORCE_MAG if a == 1 else -FORCE_MAG for a in range(2)])

    @staticmethod
    def load(raw_state: np.ndarray) -> np.ndarray:
        """Kernel state ``[4, E]`` from the unwrapped ``state`` of each start."""
        return np.ascontiguousarray(raw_state, dtype=np.float64)

    @staticmethod
    def returns(lengths: np.ndarray, terminated: np.ndarray) -> np.ndarray:
        """Undiscounted returns from episode lengths."""
        return lengths.astype(np.float64)

    def step(self, s: np.ndarray, force: np.ndarray, obs: np.ndarray, term: np.ndarray) -> None:
        """Advance every environment one step in place; write observations and ends."""
        n = s.shape[1]
        x, x_dot, theta, theta_dot = s
        cos, sin, temp, acc, t1, t2 = (row[:n] for row in self._buf)
        self._cos(theta, out=cos)
        self._sin(theta, out=sin)
        # temp = (force + polemass_length * theta_dot**2 * sin) / total_mass
        np.multiply(theta_dot, theta_dot, out=t1)
        np.multiply(POLEMASS_LENGTH, t1, out=t1)
        np.multiply(t1, sin, out=t1)
        np.add(force, t1, out=t1)
        np.divide(t1, TOTAL_MASS, out=temp)
        # thetaacc = (g * sin - cos * temp) / (length * (4/3 - masspole * cos**2 / total_mass))
        np.multiply(GRAVITY, sin, out=t1)
        np.multiply(cos, temp, out=t2)
        np.subtract(t1, t2, out=t1)
        np.multiply(cos, cos, out=t2)
        np.multiply(MASSPOLE, t2, out=t2)
        np.divide(t2, TOTAL_MASS, out=t2)
        np.subtract(4.0 / 3.0, t2, out=t2)
        np.multiply(LENGTH, t2, out=t2)
        np.divide(t1, t2, out=acc)  # thetaacc
        # xacc = temp - polemass_length * thetaacc * cos / total_mass
        np.multiply(POLEMASS_LENGTH, acc, out=t1)
        np.multiply(t1, cos, out=t1)
        np.divide(t1, TOTAL_MASS, out=t1)
        np.subtract(temp, t1, out=temp)  # xacc
        # Euler: each variable moves with the rate of the previous state
        np.multiply(TAU, x_dot, out=t1)
        np.add(x, t1, out=x)
        np.multiply(TAU, temp, out=t1)
        np.add(x_dot, t1, out=x_dot)
        np.multiply(TAU, theta_dot, out=t1)
        np.add(theta, t1, out=theta)
        np.multiply(TAU, acc, out=t1)
        np.add(theta_dot, t1, out=theta_dot)
        # terminated: x outside +-2.4 or theta outside +-12 degrees (|v| > c is exact)
        np.abs(x, out=t1)
        np.greater(t1, X_THRESHOLD, out=term)
        np.abs(theta, out=t1)
        flag = self._flag[:n]
        np.greater(t1, THETA_THRESHOLD, out=flag)
        np.logical_or(term, flag, out=term)
        obs[...] = s
