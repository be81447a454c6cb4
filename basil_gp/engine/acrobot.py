"""Acrobot as a vectorised NumPy kernel, bit for bit Gymnasium's ``AcrobotEnv``.

Gymnasium integrates the "book" dynamics with its own ``rk4`` on NumPy scalars; here the
same Runge-Kutta stages run on whole arrays, operation for operation. Two details keep it
exact:

- ``x ** 2`` on a NumPy float64 scalar calls the C library's ``pow``, which is not always
  ``x * x`` (about 1 value in 1,000 differs in the last bit), while ``x ** 2`` on an array
  is ``x * x``. ``np.float_power(x, 2.0)`` calls ``pow`` element by element, so the kernel
  squares with it (see :mod:`basil_gp.engine.exact`, which checks this on the machine).
- the start state is float32 (Gymnasium draws it so) and is widened on the first step,
  as ``np.append`` does; the first observation is the one ``reset`` returned.
"""

from __future__ import annotations

from math import pi

import numpy as np

from .exact import exact_math

# The constants as AcrobotEnv defines them.
DT = 0.2
LINK_LENGTH_1 = 1.0
LINK_MASS_1 = 1.0
LINK_MASS_2 = 1.0
LINK_COM_POS_1 = 0.5
LINK_COM_POS_2 = 0.5
LINK_MOI = 1.0
MAX_VEL_1 = 4 * pi
MAX_VEL_2 = 9 * pi
AVAIL_TORQUE = [-1.0, 0.0, +1]

# _dsdt's constant sub-expressions, evaluated as Python evaluates them (left to right).
m1, m2, l1 = LINK_MASS_1, LINK_MASS_2, LINK_LENGTH_1
lc1, lc2, I1, I2, g = LINK_COM_POS_1, LINK_COM_POS_2, LINK_MOI, LINK_MOI, 9.8
D1_A = m1 * lc1**2  # d1 = D1_A + m2 * (D1_B + D1_C * cos(theta2)) + I1 + I2
D1_B = l1**2 + lc2**2
D1_C = 2 * l1 * lc2
D2_A = lc2**2  # d2 = m2 * (D2_A + D2_B * cos(theta2)) + I2
D2_B = l1 * lc2
PHI2_K = m2 * lc2 * g  # phi2 = PHI2_K * cos(theta1 + theta2 - pi / 2.0)
PHI1_A = -m2 * l1 * lc2  # phi1 = PHI1_A * dtheta2**2 * sin(theta2)
PHI1_B = 2 * m2 * l1 * lc2  # - PHI1_B * dtheta2 * dtheta1 * sin(theta2)
PHI1_C = (m1 * lc1 + m2 * l1) * g  # + PHI1_C * cos(theta1 - pi / 2) + phi2
DD2_A = m2 * l1 * lc2  # ddtheta2 = (a + d2 / d1 * phi1 - DD2_A * dtheta1**2 * sin(theta2) - phi2)
DD2_DEN = m2 * lc2**2 + I2  # / (DD2_DEN - d2**2 / d1)
HALF_PI = pi / 2.0
RK_DT = DT - 0  # rk4: t = [0, dt]; dt = t[1] - t[0]
RK_DT2 = RK_DT / 2.0
RK_DT6 = RK_DT / 6.0


class AcrobotKernel:
    """``Acrobot-v1`` for ``n`` environments at once.

    State rows: theta1, theta2, dtheta1, dtheta2, then cos(theta2) and sin(theta2), kept
    from the last observation for the next step's first Runge-Kutta stage (float64).
    Reward -1 on every step but a terminating one (0).

    Example:
        >>> k = AcrobotKernel(capacity=1)
        >>> state = k.load(np.zeros((4, 1))); obs = np.empty((6, 1), np.float32)
        >>> term = np.empty(1, bool)
        >>> k.step(state, k.action_values()[[2]], obs, term)
        >>> obs[[0, 4], 0].tolist(), term.tolist()
        ([0.9999120235443115, -0.1286618560552597], [False])
    """

    entry_point = "gymnasium.envs.classic_control.acrobot:AcrobotEnv"
    n_state = 6
    obs_dim = 6
    n_actions = 3

    def __init__(self, capacity: int):
        self._buf = np.empty((32, capacity))
        self._flag = np.empty(capacity, dtype=bool)
        m = exact_math()
        self._pow2, self._sin, self._cos = m.pow2, m.sin, m.cos

    @staticmethod
    def action_values() -> np.ndarray:
        """The torque of each action (``AVAIL_TORQUE``), widened as ``np.append`` does."""
        return np.array(AVAIL_TORQUE, dtype=np.float64)

    @staticmethod
    def load(raw_state: np.ndarray) -> np.ndarray:
        """Kernel state ``[6, E]`` from the unwrapped (float32) ``state`` of each start."""
        s = np.empty((6, raw_state.shape[1]))
        s[:4] = raw_state
        m = exact_math()
        m.cos(s[1], out=s[4])
        m.sin(s[1], out=s[5])
        return s

    @staticmethod
    def returns(lengths: np.ndarray, terminated: np.ndarray) -> np.ndarray:
        """Undiscounted returns: -1 per step, 0 for a terminating last step."""
        return -(lengths - terminated).astype(np.float64)

    def _dsdt(self, th1, th2, dth1, dth2, c2, s2, a, dd1, dd2, tmp) -> None:
        """``AcrobotEnv._dsdt`` ("book"): writes ddtheta1, ddtheta2 into dd1, dd2."""
        pow2, cos = self._pow2, self._cos
        d1, d2, phi1, phi2, t = tmp
        # d1 = m1 * lc1**2 + m2 * (l1**2 + lc2**2 + 2 * l1 * lc2 * cos(theta2)) + I1 + I2
        np.multiply(D1_C, c2, out=d1)
        np.add(D1_B, d1, out=d1)
        np.multiply(m2, d1, out=d1)
        np.add(D1_A, d1, out=d1)
        np.add(d1, I1, out=d1)
        np.add(d1, I2, out=d1)
        # d2 = m2 * (lc2**2 + l1 * lc2 * cos(theta2)) + I2
        np.multiply(D2_B, c2, out=d2)
        np.add(D2_A, d2, out=d2)
        np.multiply(m2, d2, out=d2)
        np.add(d2, I2, out=d2)
        # phi2 = m2 * lc2 * g * cos(theta1 + theta2 - pi / 2.0)
        np.add(th1, th2, out=phi2)
        np.subtract(phi2, HALF_PI, out=phi2)
        cos(phi2, out=phi2)
        np.multiply(PHI2_K, phi2, out=phi2)
        # phi1 = -m2*l1*lc2 * dtheta2**2 * sin(theta2)
        #        - 2*m2*l1*lc2 * dtheta2 * dtheta1 * sin(theta2)
        #        + (m1*lc1 + m2*l1) * g * cos(theta1 - pi / 2) + phi2
        pow2(dth2, out=phi1)
        np.multiply(PHI1_A, phi1, out=phi1)
        np.multiply(phi1, s2, out=phi1)
        np.multiply(PHI1_B, dth2, out=t)
        np.multiply(t, dth1, out=t)
        np.multiply(t, s2, out=t)
        np.subtract(phi1, t, out=phi1)
        np.subtract(th1, HALF_PI, out=t)
        cos(t, out=t)
        np.multiply(PHI1_C, t, out=t)
        np.add(phi1, t, out=phi1)
        np.add(phi1, phi2, out=phi1)
        # ddtheta2 = (a + d2 / d1 * phi1 - m2*l1*lc2 * dtheta1**2 * sin(theta2) - phi2)
        #            / (m2 * lc2**2 + I2 - d2**2 / d1)
        np.divide(d2, d1, out=dd2)
        np.multiply(dd2, phi1, out=dd2)
        np.add(a, dd2, out=dd2)
        pow2(dth1, out=t)
        np.multiply(DD2_A, t, out=t)
        np.multiply(t, s2, out=t)
        np.subtract(dd2, t, out=dd2)
        np.subtract(dd2, phi2, out=dd2)
        pow2(d2, out=t)
        np.divide(t, d1, out=t)
        np.subtract(DD2_DEN, t, out=t)
        np.divide(dd2, t, out=dd2)
        # ddtheta1 = -(d2 * ddtheta2 + phi1) / d1
        np.multiply(d2, dd2, out=dd1)
        np.add(dd1, phi1, out=dd1)
        np.negative(dd1, out=dd1)
        np.divide(dd1, d1, out=dd1)

    def step(self, s: np.ndarray, a: np.ndarray, obs: np.ndarray, term: np.ndarray) -> None:
        """Advance every environment one step in place; write observations and ends.

        The four state rows go through each Runge-Kutta combination together, as one
        ``[4, n]`` array: the same operations on every element, fewer NumPy calls.
        """
        n = s.shape[1]
        sin, cos = self._sin, self._cos
        mul, add = np.multiply, np.add
        b = self._buf[:, :n]
        y0 = s[:4]
        ks = (b[0:4], b[4:8], b[8:12], b[12:16])  # each: dtheta1, dtheta2, dd1, dd2
        y = b[16:20]  # the stage's input state
        cs = b[20:22]  # cos, sin of the stage's theta2
        tmp = b[22:27]
        acc = b[28:32]
        # rk4: k1 = f(y0); k2 = f(y0 + dt2 k1); k3 = f(y0 + dt2 k2); k4 = f(y0 + dt k3)
        for stage, k in enumerate(ks):
            if stage == 0:
                state = y0
                c2, s2 = s[4], s[5]
            else:
                mul(RK_DT if stage == 3 else RK_DT2, ks[stage - 1], out=y)
                add(y0, y, out=y)
                state = y
                c2, s2 = cs
                cos(y[1], out=c2)
                sin(y[1], out=s2)
            th1, th2, dth1, dth2 = state
            k[0:2] = state[2:4]
            self._dsdt(th1, th2, dth1, dth2, c2, s2, a, k[2], k[3], tmp)
        # y0 + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        k1, k2, k3, k4 = ks
        mul(2, k2, out=acc)
        add(k1, acc, out=acc)
        mul(2, k3, out=y)
        add(acc, y, out=acc)
        add(acc, k4, out=acc)
        mul(RK_DT6, acc, out=acc)
        add(y0, acc, out=y0)
        # wrap the angles into [-pi, pi], bound the velocities
        for i in (0, 1):
            _wrap(y0[i], -pi, pi)
        np.clip(y0[2], -MAX_VEL_1, MAX_VEL_1, out=y0[2])
        np.clip(y0[3], -MAX_VEL_2, MAX_VEL_2, out=y0[3])
        # observation [cos t1, sin t1, cos t2, sin t2, dt1, dt2]; keep cos/sin t2 for later
        c0, s0 = b[20], b[21]
        cos(y0[0], out=c0)
        sin(y0[0], out=s0)
        cos(y0[1], out=s[4])
        sin(y0[1], out=s[5])
        obs[0:2] = b[20:22]
        obs[2:4] = s[4:6]
        obs[4:6] = y0[2:4]
        # terminal: -cos(s[0]) - cos(s[1] + s[0]) > 1.0
        t, neg = b[22], b[23]
        add(y0[1], y0[0], out=t)
        cos(t, out=t)
        np.negative(c0, out=neg)
        np.subtract(neg, t, out=neg)
        np.greater(neg, 1.0, out=term)


def _wrap(x: np.ndarray, m: float, big_m: float) -> None:
    """Acrobot's ``wrap`` in place: subtract (add) ``M - m`` while above ``M`` (below m)."""
    diff = big_m - m
    over = x > big_m
    while over.any():
        np.subtract(x, diff, out=x, where=over)
        np.greater(x, big_m, out=over)
    under = x < m
    while under.any():
        np.add(x, diff, out=x, where=under)
        np.less(x, m, out=under)
