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
        self._buf = np.empty((5, capacity))
        self._rates = np.empty((4, capacity))  # x_dot, xacc, theta_dot, thetaacc
        self._flags = np.empty((2, capacity), dtype=bool)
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
        mul, add, sub, div = np.multiply, np.add, np.subtract, np.divide
        cos, sin, t1, t2, temp = b = self._buf[:, :n]
        rates, flags = self._rates[:, :n], self._flags[:, :n]
        theta, theta_dot = s[2], s[3]
        self._cos(theta, cos)
        self._sin(theta, sin)
        # temp = (force + polemass_length * theta_dot**2 * sin) / total_mass
        mul(theta_dot, theta_dot, t1)
        mul(_POLEMASS_LENGTH, t1, t1)
        mul(t1, sin, t1)
        add(force, t1, t1)
        div(t1, _TOTAL_MASS, temp)
        # thetaacc = (g * sin - cos * temp) / (length * (4/3 - masspole * cos**2 / total_mass))
        mul(_GRAVITY, sin, t1)
        mul(cos, temp, t2)
        sub(t1, t2, t1)
        mul(cos, cos, t2)
        mul(_MASSPOLE, t2, t2)
        div(t2, _TOTAL_MASS, t2)
        sub(_FOUR_THIRDS, t2, t2)
        mul(_LENGTH, t2, t2)
        div(t1, t2, rates[3])
        # xacc = temp - polemass_length * thetaacc * cos / total_mass
        mul(_POLEMASS_LENGTH, rates[3], t1)
        mul(t1, cos, t1)
        div(t1, _TOTAL_MASS, t1)
        sub(temp, t1, rates[1])
        # Euler, all four at once: s + tau * (x_dot, xacc, theta_dot, thetaacc)
        rates[0::2] = s[1::2]
        mul(_TAU, rates, rates)
        add(s, rates, s)
        # terminated: x outside +-2.4 or theta outside +-12 degrees (|v| > c is exact)
        np.abs(s[0::2], b[2:4])
        np.greater(b[2:4], _LIMITS, flags)
        np.logical_or(flags[0], flags[1], term)
        obs[...] = s


# 0-d arrays: NumPy takes them faster than Python floats, with the same float64 values.
_POLEMASS_LENGTH, _TOTAL_MASS, _GRAVITY, _MASSPOLE, _LENGTH, _TAU = (
    np.array(v) for v in (POLEMASS_LENGTH, TOTAL_MASS, GRAVITY, MASSPOLE, LENGTH, TAU)
)
_FOUR_THIRDS = np.array(4.0 / 3.0)
_LIMITS = np.array([[X_THRESHOLD], [THETA_THRESHOLD]])
