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
        self._rates = np.empty((4, capacity))  # x_dot, xacc, theta_dot, thetaacc
        self._flags = np.empty((2, capacity), dtype=bool)
        m = exact_math()
        self._sin, self._cos = m.sin, m.cos
        self._bound: tuple[np.ndarray, ...] | None = None  # the arrays the views were made for

    def _bind(self, s: np.ndarray, obs: np.ndarray, term: np.ndarray) -> None:
        n = s.shape[1]
        b = self._buf[:, :n]
        rates = self._rates[:, :n]
        self._views = (
            b[0], b[1], b[4], b[5], b[2:4], b[4:6], rates, rates[0::2], rates[1], rates[3],
            self._flags[:, :n], s[0::2], s[1::2], s[2], s[3],
        )
        self._bound = (s, obs, term)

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
        bound = self._bound
        if bound is None or bound[0] is not s or bound[1] is not obs or bound[2] is not term:
            self._bind(s, obs, term)
        cos, sin, u, v, pair, pos_abs, rates, rates_pos, xacc, thetaacc, flags, s_pos, s_vel, \
            theta, theta_dot = self._views
        mul, add, sub, div = np.multiply, np.add, np.subtract, np.divide
        self._cos(theta, cos)
        self._sin(theta, sin)
        # pair = [temp, masspole * cos**2 / total_mass], computed side by side, where
        # temp = (force + polemass_length * theta_dot**2 * sin) / total_mass
        t, c2 = pair
        mul(theta_dot, theta_dot, t)
        mul(cos, cos, c2)
        mul(_PML_MP, pair, pair)
        mul(t, sin, t)
        add(force, t, t)
        div(pair, _TOTAL_MASS, pair)
        # thetaacc = (g * sin - cos * temp) / (length * (4/3 - masspole * cos**2 / total_mass))
        sub(_FOUR_THIRDS, c2, c2)
        mul(_LENGTH, c2, c2)
        mul(_GRAVITY, sin, u)
        mul(cos, t, v)
        sub(u, v, u)
        div(u, c2, thetaacc)
        # xacc = temp - polemass_length * thetaacc * cos / total_mass
        mul(_POLEMASS_LENGTH, thetaacc, u)
        mul(u, cos, u)
        div(u, _TOTAL_MASS, u)
        sub(t, u, xacc)
        # Euler, all four at once: s + tau * (x_dot, xacc, theta_dot, thetaacc)
        rates_pos[...] = s_vel
        mul(_TAU, rates, rates)
        add(s, rates, s)
        # terminated: x outside +-2.4 or theta outside +-12 degrees (|v| > c is exact)
        np.abs(s_pos, pos_abs)
        np.greater(pos_abs, _LIMITS, flags)
        np.logical_or(flags[0], flags[1], term)
        obs[...] = s


# 0-d arrays: NumPy takes them faster than Python floats, with the same float64 values.
_POLEMASS_LENGTH, _TOTAL_MASS, _GRAVITY, _MASSPOLE, _LENGTH, _TAU = (
    np.array(v) for v in (POLEMASS_LENGTH, TOTAL_MASS, GRAVITY, MASSPOLE, LENGTH, TAU)
)
_FOUR_THIRDS = np.array(4.0 / 3.0)
_PML_MP = np.array([[POLEMASS_LENGTH], [MASSPOLE]])
_LIMITS = np.array([[X_THRESHOLD], [THETA_THRESHOLD]])
