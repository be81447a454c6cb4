"""The native kernels compiled with Numba: one scalar loop per episode, no batch at all.

The NumPy kernels step thousands of environments as whole arrays, so every step costs a
fixed hundred-odd NumPy calls however few environments are still running; the last,
longest episodes of a batch run almost alone at that price. Here each episode is a plain
loop compiled to machine code, with the policy's decision inlined: the cost is the
arithmetic of the step itself, whatever the episode lengths.

The step functions transcribe the NumPy kernels operation for operation in the same
float64 order (the NumPy kernels are in turn transcriptions of Gymnasium's), and compare
as :meth:`Policy.act <basil_gp.Policy.act>` does: the float32 observation widened to
float64 against the float64 threshold, NaN failing every predicate. Two details keep the
bits exact:

- ``x ** 2`` is the C library's ``pow`` (see :mod:`basil_gp.engine.exact`), which is
  ``x * x`` except where that product's rounding error nears half a unit in the last
  place. :func:`_square` computes the error exactly (a fused multiply-add) and calls
  ``pow`` only there, under glibc, whose ``pow`` is documented within 0.54 ULP (so it
  must round to ``x * x`` when the error is below 0.45 ULP); with another C library it
  always calls ``pow``. The exponent reaches the compiled code as a run-time argument, so
  that LLVM cannot turn the call into ``x * x`` itself;
- ``sin``/``cos`` are the C library's, as NumPy's are on the machines checked.

:func:`jit_ready` checks both on the machine (once per process, against NumPy); where
Numba is missing or a check fails, evaluation keeps to the NumPy kernels.
"""

from __future__ import annotations

import functools
import math
import platform
import threading
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import acrobot as ac
from . import cartpole as cp
from . import mountain_car as mc
from .acrobot import AcrobotKernel
from .arrays import CompiledPolicies, followed_references
from .cartpole import CartPoleKernel
from .mountain_car import MountainCarKernel
from .numpy_kernels import Rollout
from .starts import start_states

try:
    import numba
except ImportError:  # pragma: no cover - numba is a dependency; kept optional at run time
    numba = None  # type: ignore[assignment]

TASK_CODES = {CartPoleKernel: 0, MountainCarKernel: 1, AcrobotKernel: 2}
# the most (path, step) entries a call keeps for shared paths (at most 160 bytes each)
MAX_PATH_STEPS = 1_000_000
# a policy run alone (a validation) on this many episodes or more keeps its paths for the
# next one, where their steps at the time limit fit LONE_STEPS (64 bytes each on
# Acrobot-v1, twice: the paths kept and the arrays the next ones are written into)
LONE_EPISODES = 100
LONE_STEPS = 1_500_000
# ... on the kernels whose step costs well above a decision: CartPole-v1's and
# MountainCar-v0's cost about what one does, so following saved nothing there and
# recording cost more (CartPole-v1 searched in a median 0.27 s against 0.15 s)
FOLLOW_ALONE = frozenset({AcrobotKernel})
TWO = 2.0  # the exponent of pow, passed at run time (see the module docstring)
TWO_52 = 4503599627370496.0  # 2**52: the unit times this is p where p is a power of two
# p * ULP_PROBE lies strictly between half a unit in the last place of p and one and a
# half, so p + p * ULP_PROBE rounds to the next float up and (p + p * ULP_PROBE) - p is
# the unit itself, exactly (any normal p > 0)
ULP_PROBE = 2.0**-53 + 2.0**-105
# glibc's pow is within 0.54 ULP (sysdeps/ieee754/dbl-64/e_pow.c), the fast path's premise
SQUARE_FAST = platform.libc_ver()[0] == "glibc"


def _njit(f):
    return numba.njit(cache=True, nogil=True)(f) if numba is not None else f


_fma: Any = None  # without Numba the compiled kernels never run
if numba is not None:
    from numba.core import types as _types
    from numba.extending import intrinsic as _intrinsic

    @_intrinsic
    def _fma_intrinsic(typingctx, a, b, c):
        """``a * b + c`` rounded once: LLVM's ``fma``, the instruction where the CPU has
        one, else the C library's ``fma``; correct either way."""
        def codegen(context, builder, signature, args):
            return builder.fma(*args)

        return _types.float64(_types.float64, _types.float64, _types.float64), codegen

    _fma = _fma_intrinsic


# ---------------------------------------------------------------------------- CartPole
@_njit
def _cartpole_step(s, force, obs):
    x, x_dot, theta, theta_dot = s[0], s[1], s[2], s[3]
    cos = math.cos(theta)
    sin = math.sin(theta)
    t = theta_dot * theta_dot
    c2 = cos * cos
    t = cp.POLEMASS_LENGTH * t
    c2 = cp.MASSPOLE * c2
    t = t * sin
    t = force + t
    t = t / cp.TOTAL_MASS
    c2 = c2 / cp.TOTAL_MASS
    c2 = 4.0 / 3.0 - c2
    c2 = cp.LENGTH * c2
    thetaacc = (cp.GRAVITY * sin - cos * t) / c2
    xacc = t - cp.POLEMASS_LENGTH * thetaacc * cos / cp.TOTAL_MASS
    x = x + cp.TAU * x_dot
    x_dot = x_dot + cp.TAU * xacc
    theta = theta + cp.TAU * theta_dot
    theta_dot = theta_dot + cp.TAU * thetaacc
    s[0], s[1], s[2], s[3] = x, x_dot, theta, theta_dot
    for i in range(4):
        obs[i] = s[i]
    return abs(x) > cp.X_THRESHOLD or abs(theta) > cp.THETA_THRESHOLD


# ------------------------------------------------------------------------- MountainCar
@_njit
def _mountain_car_step(s, push, obs):
    position, velocity = s[0], s[1]
    velocity = velocity + (push + math.cos(3.0 * position) * -mc.GRAVITY)
    velocity = min(max(velocity, -mc.MAX_SPEED), mc.MAX_SPEED)
    position = position + velocity
    position = min(max(position, mc.MIN_POSITION), mc.MAX_POSITION)
    if position == mc.MIN_POSITION and velocity < 0.0:
        velocity = 0.0
    s[0], s[1] = position, velocity
    obs[0], obs[1] = position, velocity
    return position >= mc.GOAL_POSITION and velocity >= mc.GOAL_VELOCITY


# ----------------------------------------------------------------------------- Acrobot
@_njit
def _square(x, two):
    """``pow(x, 2)`` of the C library, as cheaply as the premise above allows."""
    p = x * x
    if SQUARE_FAST and 1e-140 < abs(x) < 1e140:  # p and its error are normal floats
        err = _fma(x, x, -p)  # x * x - p, exactly
        ulp = (p + p * ULP_PROBE) - p  # the unit in the last place of p
        # a power of two has finer floats just below it: leave it to pow
        if ulp * TWO_52 != p and abs(err) <= 0.45 * ulp:
            return p
    return x**two


@_njit
def _acrobot_dsdt(th1, th2, dth1, dth2, c2, s2, a, two):
    d1 = ac.D1_A + ac.m2 * (ac.D1_B + ac.D1_C * c2) + ac.I1 + ac.I2
    d2 = ac.m2 * (ac.D2_A + ac.D2_B * c2) + ac.I2
    phi2 = ac.PHI2_K * math.cos(th1 + th2 - ac.HALF_PI)
    phi1 = (
        ac.PHI1_A * _square(dth2, two) * s2
        - ac.PHI1_B * dth2 * dth1 * s2
        + ac.PHI1_C * math.cos(th1 - ac.HALF_PI)
        + phi2
    )
    dd2 = (a + d2 / d1 * phi1 - ac.DD2_A * _square(dth1, two) * s2 - phi2) / (
        ac.DD2_DEN - _square(d2, two) / d1
    )
    dd1 = -(d2 * dd2 + phi1) / d1
    return dd1, dd2


@_njit
def _wrap(x, m, big_m):
    diff = big_m - m
    while x > big_m:
        x = x - diff
    while x < m:
        x = x + diff
    return x


@_njit
def _acrobot_step(s, torque, obs, work, two):
    y, k = work[4], work[:4]  # k: per stage dtheta1, dtheta2, ddtheta1, ddtheta2
    c2, s2 = s[4], s[5]
    for stage in range(4):
        if stage == 0:
            for i in range(4):
                y[i] = s[i]
        else:
            h = ac.RK_DT if stage == 3 else ac.RK_DT2
            for i in range(4):
                y[i] = s[i] + h * k[stage - 1, i]
            c2 = math.cos(y[1])
            s2 = math.sin(y[1])
        k[stage, 0], k[stage, 1] = y[2], y[3]
        k[stage, 2], k[stage, 3] = _acrobot_dsdt(y[0], y[1], y[2], y[3], c2, s2, torque, two)
    for i in range(4):
        acc = k[0, i] + 2.0 * k[1, i]
        acc = acc + 2.0 * k[2, i]
        acc = acc + k[3, i]
        s[i] = s[i] + ac.RK_DT6 * acc
    s[0] = _wrap(s[0], -math.pi, math.pi)
    s[1] = _wrap(s[1], -math.pi, math.pi)
    s[2] = min(max(s[2], -ac.MAX_VEL_1), ac.MAX_VEL_1)
    s[3] = min(max(s[3], -ac.MAX_VEL_2), ac.MAX_VEL_2)
    c0 = math.cos(s[0])
    s[4] = math.cos(s[1])
    s[5] = math.sin(s[1])
    obs[0], obs[1], obs[2], obs[3] = c0, math.sin(s[0]), s[4], s[5]
    obs[4], obs[5] = s[2], s[3]
    return -c0 - math.cos(s[1] + s[0]) > 1.0


# -------------------------------------------------------------------------- the rollout
@_njit
def _decide(p, obs, dims, greater, thresholds, n_preds, n_rules):
    """The firing rule of policy ``p`` on ``obs`` (``R``: the fallback)."""
    for r in range(n_rules[p]):
        fired = True
        for m in range(n_preds[p, r]):
            v = np.float64(obs[dims[p, r, m]])
            if not (v > thresholds[p, r, m] if greater[p, r, m] else v < thresholds[p, r, m]):
                fired = False
                break
        if fired:
            return r
    return dims.shape[1]


@_njit
def _rollout(
    task, start, first_obs, n_ep, dims, greater, thresholds, n_preds, n_rules, values, chosen,
    reference, slot, max_steps, details, lengths, terminated, state_sum, state_min, state_max,
    counts, two, path_s, path_obs, path_act, path_sum, path_min, path_max,
):
    """Every (policy, episode) item, episode by episode, to its end; writes the outputs.

    A policy with a ``reference`` (an earlier policy, ``-1``: none) first walks that
    policy's recorded path of the episode, deciding at each state: while it picks the
    same actions it is on the same path (the tasks are deterministic), so it takes the
    path's steps without stepping the physics, and from the first state where it picks
    another action it steps on from there. A policy with a ``slot`` (``-1``: none)
    records its path there, its states and actions and, with ``details``, its statistics
    before each step.
    """
    d = first_obs.shape[0]
    n_pol = reference.shape[0]
    s = np.empty(start.shape[0])
    obs = np.empty(d, np.float32)
    work = np.empty((5, 4))  # scratch rows of an Acrobot step
    for e in range(n_ep):
        for p in range(n_pol):
            item = p * n_ep + e
            steps, term = 0, False
            q, k = reference[p], slot[p]
            if q >= 0:
                j, done = slot[q], q * n_ep + e
                n_path = lengths[done]
                while steps < n_path:
                    r = _decide(p, path_obs[j, steps], dims, greater, thresholds, n_preds, n_rules)
                    if chosen[p, r] != path_act[j, steps]:
                        break
                    if details:
                        counts[p, r] += 1
                    steps += 1
                if steps == n_path:  # the reference's path to its end
                    lengths[item], terminated[item] = n_path, terminated[done]
                    if details:
                        state_sum[item] = state_sum[done]
                        state_min[item] = state_min[done]
                        state_max[item] = state_max[done]
                    continue
                s[:] = path_s[j, steps]  # where it turns away: on from that state
                obs[:] = path_obs[j, steps]
                if details:
                    state_sum[item] = path_sum[j, steps]
                    state_min[item] = path_min[j, steps]
                    state_max[item] = path_max[j, steps]
            else:
                s[:] = start[:, e]
                obs[:] = first_obs[:, e]
            while steps < max_steps and not term:
                r = _decide(p, obs, dims, greater, thresholds, n_preds, n_rules)
                if k >= 0:
                    path_s[k, steps] = s
                    path_obs[k, steps] = obs
                    path_act[k, steps] = chosen[p, r]
                    if details:
                        path_sum[k, steps] = state_sum[item]
                        path_min[k, steps] = state_min[item]
                        path_max[k, steps] = state_max[item]
                if details:
                    for i in range(d):
                        state_sum[item, i] += obs[i]
                        state_min[item, i] = min(state_min[item, i], obs[i])
                        state_max[item, i] = max(state_max[item, i], obs[i])
                    counts[p, r] += 1
                a = values[p, r]
                # _step's dispatch, written out: calling _step (even inlined) made an
                # Acrobot step 5-9 % slower here (2-core Xeon, 10 x 1,000 episodes of one
                # policy)
                if task == 0:
                    term = _cartpole_step(s, a, obs)
                elif task == 1:
                    term = _mountain_car_step(s, a, obs)
                else:
                    term = _acrobot_step(s, a, obs, work, two)
                steps += 1
            lengths[item] = steps
            terminated[item] = term


@_njit
def _rollout_alone(
    task, start, first_obs, dims, greater, thresholds, n_preds, n_rules, values, chosen,
    max_steps, lengths, terminated, two, old_at, old_s, old_obs, old_act, old_term, new_at,
    new_s, new_obs, new_act,
):
    """One policy on every episode, along the paths another policy took there (``old_*``,
    episode ``e``'s steps from ``old_at[e]`` to ``old_at[e + 1]``; none where ``old_at`` is
    empty) while it picks the same actions, stepping on from where it picks another;
    records its own paths in ``new_*`` and returns their total length."""
    d = first_obs.shape[0]
    s = np.empty(start.shape[0])
    obs = np.empty(d, np.float32)
    work = np.empty((5, 4))  # scratch rows of an Acrobot step
    at = 0
    for e in range(start.shape[1]):
        new_at[e] = at
        steps, term = 0, False
        if old_at.shape[0]:
            o, n_path = old_at[e], old_at[e + 1] - old_at[e]
            while steps < n_path:
                r = _decide(0, old_obs[o + steps], dims, greater, thresholds, n_preds, n_rules)
                if chosen[0, r] != old_act[o + steps]:
                    break
                steps += 1
            new_s[at : at + steps] = old_s[o : o + steps]
            new_obs[at : at + steps] = old_obs[o : o + steps]
            new_act[at : at + steps] = old_act[o : o + steps]
            at += steps
            if steps == n_path:  # the other policy's path to its end
                lengths[e], terminated[e] = n_path, old_term[e]
                continue
            s[:] = old_s[o + steps]
            obs[:] = old_obs[o + steps]
        else:
            s[:] = start[:, e]
            obs[:] = first_obs[:, e]
        while steps < max_steps and not term:
            r = _decide(0, obs, dims, greater, thresholds, n_preds, n_rules)
            new_s[at] = s
            new_obs[at] = obs
            new_act[at] = chosen[0, r]
            at += 1
            a = values[0, r]
            # _step's dispatch, written out as in _rollout: calling _step, or the same
            # function compiled with inline="always", made a validation of one Acrobot-v1
            # policy on 3,000 episodes 10-15 % slower (95-99 ms against 86 ms, AMD EPYC)
            if task == 0:
                term = _cartpole_step(s, a, obs)
            elif task == 1:
                term = _mountain_car_step(s, a, obs)
            else:
                term = _acrobot_step(s, a, obs, work, two)
            steps += 1
        lengths[e] = steps
        terminated[e] = term
    new_at[start.shape[1]] = at
    return at


@dataclass(frozen=True)
class LonePaths:
    """The paths one policy took through some episodes, kept for the next policy run
    alone on them (:func:`rollout_jit`): per step the kernel state, the observation and
    the action, episode ``e``'s from ``at[e]`` to ``at[e + 1]``, and how each ended. The
    arrays have room for every episode to run to the time limit; only the pages the
    steps wrote are memory."""

    key: tuple
    at: np.ndarray
    s: np.ndarray
    obs: np.ndarray
    act: np.ndarray
    terminated: np.ndarray


# Per thread, the last lone policy's paths (one task, time limit and episode list at a
# time) as ``last``, and as ``spare`` the arrays of the paths before, which the next one
# writes its own into: a search validates one policy after another on the same
# episodes, most of them a few edits apart, so each follows the last one's paths where
# it acts alike
_alone_paths = threading.local()


def forget_paths() -> None:
    """Drop the paths kept for the next policy run alone, as a fresh process has none."""
    _alone_paths.last = _alone_paths.spare = None


def _alone(kernel_cls, compiled: CompiledPolicies, task_id: str, seeds, max_steps: int,
           start: np.ndarray, first_obs: np.ndarray) -> Rollout:
    """:func:`rollout_jit` of one policy, along the last lone policy's paths on the same
    episodes (the same returns, in fewer steps where the two act alike)."""
    n_ep, d = len(seeds), kernel_cls.obs_dim
    seeds = np.ascontiguousarray(seeds, dtype=np.int64)
    key = (kernel_cls, task_id, max_steps, seeds.tobytes())
    last, spare = getattr(_alone_paths, "last", None), getattr(_alone_paths, "spare", None)
    old = last if last is not None and last.key == key else None
    new = spare if old is not None and spare is not None and spare.key == key else None
    if new is None:
        cap = n_ep * max_steps
        new = LonePaths(key, np.empty(n_ep + 1, np.int64), np.empty((cap, start.shape[0])),
                        np.empty((cap, d), np.float32), np.empty(cap, np.intp),
                        np.empty(n_ep, bool))
    lengths = np.zeros(n_ep, np.int64)
    chosen = compiled.action_table().astype(np.intp)
    follow = old or LonePaths(key, np.empty(0, np.int64), new.s[:0], new.obs[:0],
                              new.act[:0], new.terminated[:0])  # nothing to follow
    _rollout_alone(
        TASK_CODES[kernel_cls], start, first_obs, compiled.dims, compiled.is_greater,
        compiled.thresholds, compiled.predicate_mask.sum(axis=2).astype(np.intp),
        compiled.n_rules.astype(np.intp), kernel_cls.action_values()[chosen].astype(np.float64),
        chosen, max_steps, lengths, new.terminated, TWO,
        follow.at, follow.s, follow.obs, follow.act, follow.terminated,
        new.at, new.s, new.obs, new.act,
    )
    _alone_paths.last, _alone_paths.spare = new, old
    return Rollout(returns=kernel_cls.returns(lengths, new.terminated).reshape(1, n_ep),
                   lengths=lengths.reshape(1, n_ep))


def rollout_jit(kernel_cls, compiled: CompiledPolicies, task_id: str, seeds, max_steps: int,
                *, details: bool = False, references=None):
    """Run every policy on every seed's episode with the compiled kernel of ``kernel_cls``.

    Same arguments and result as :func:`~basil_gp.engine.numpy_kernels.rollout_native` (no
    ``capacity``: nothing is batched), and ``references``: for each policy, an earlier
    one whose path through each episode it follows without stepping the physics while it
    picks the same actions (``-1``: none; see :func:`shared_paths`). The results are the
    same with or without them.

    Example:
        >>> from basil_gp.language.policy import Policy, Predicate, Rule
        >>> from basil_gp.engine.arrays import compile_policies
        >>> c = compile_policies([Policy([Rule((Predicate(2, ">", 0.0),), 1)], 0)])
        >>> rollout_jit(CartPoleKernel, c, "CartPole-v1", [0, 1], 500).returns
        array([[41., 51.]])
    """
    n_pol, n_ep = compiled.n_policies, len(seeds)
    total, d = n_pol * n_ep, kernel_cls.obs_dim
    raw, first_obs = start_states(task_id, seeds)
    start = np.ascontiguousarray(kernel_cls.load(raw))
    if (kernel_cls in FOLLOW_ALONE and n_pol == 1 and not details and LONE_EPISODES <= n_ep
            and total * max_steps <= LONE_STEPS):
        return _alone(kernel_cls, compiled, task_id, seeds, max_steps, start,
                      np.ascontiguousarray(first_obs, np.float32))
    r_max = compiled.max_rules
    chosen = compiled.action_table().astype(np.intp)
    values = kernel_cls.action_values()[chosen].astype(np.float64)
    n_preds = compiled.predicate_mask.sum(axis=2).astype(np.intp)
    lengths = np.zeros(total, np.int64)
    terminated = np.zeros(total, bool)
    rows = total if details else 0
    state_sum = np.zeros((rows, d))
    state_min = np.full((rows, d), np.inf, np.float32)
    state_max = np.full((rows, d), -np.inf, np.float32)
    counts = np.zeros((n_pol if details else 0, r_max + 1), np.int64)
    reference, slot = shared_paths(references, n_pol)
    n_paths = int(slot.max(initial=-1)) + 1
    if n_paths * max_steps > MAX_PATH_STEPS:  # paths too long to keep: no sharing
        reference[:], slot[:], n_paths = -1, -1, 0
    length = max_steps if n_paths else 0
    n_stats = n_paths if details else 0  # the statistics before each step
    path_s = np.empty((n_paths, length, start.shape[0]))
    path_obs = np.empty((n_paths, length, d), np.float32)
    path_act = np.empty((n_paths, length), np.intp)
    path_sum = np.empty((n_stats, length, d))
    path_min = np.empty((n_stats, length, d), np.float32)
    path_max = np.empty((n_stats, length, d), np.float32)
    if total:
        _rollout(
            TASK_CODES[kernel_cls], start, np.ascontiguousarray(first_obs, np.float32), n_ep,
            compiled.dims, compiled.is_greater, compiled.thresholds, n_preds,
            compiled.n_rules.astype(np.intp), values, chosen, reference, slot, max_steps,
            details, lengths, terminated, state_sum, state_min, state_max, counts, TWO,
            path_s, path_obs, path_act, path_sum, path_min, path_max,
        )
    shape = (n_pol, n_ep)
    out = Rollout(returns=kernel_cls.returns(lengths, terminated).reshape(shape),
                  lengths=lengths.reshape(shape))
    if details:
        out.state_sum = state_sum.reshape(shape + (d,))
        out.state_min = state_min.reshape(shape + (d,))
        out.state_max = state_max.reshape(shape + (d,))
        out.rule_counts = counts
    return out


def shared_paths(references, n_policies: int) -> tuple[np.ndarray, np.ndarray]:
    """The kernel's ``reference`` and ``slot`` arrays: each policy's reference
    (:func:`~basil_gp.engine.arrays.followed_references`) and, for a referenced policy,
    the slot its path is recorded in (numbered from 0; ``-1``: none).

    Example:
        >>> reference, slot = shared_paths([-1, 0, 0, 1, 5], 5)
        >>> reference.tolist(), slot.tolist()
        ([-1, -1, 0, 1, -1], [0, 1, -1, -1, -1])
    """
    reference = followed_references(references, n_policies)
    referenced = np.zeros(n_policies, bool)
    referenced[reference[reference >= 0]] = True
    slot = np.full(n_policies, -1, np.intp)
    slot[referenced] = np.arange(int(referenced.sum()))
    return reference, slot


@_njit
def _step(task, s, a, obs, work, two):
    if task == 0:
        return _cartpole_step(s, a, obs)
    if task == 1:
        return _mountain_car_step(s, a, obs)
    return _acrobot_step(s, a, obs, work, two)


@_njit
def _branch_values(
    task, start, first_obs, dims, greater, thresholds, n_preds, n_rules, values, chosen,
    actions, max_steps, stride, rows_obs, rows_ep, rows_t, branch_len, branch_term, two,
):
    """Policy 0 on every episode; at every ``stride``-th step, each other action in turn,
    then the policy to the end (a branch); the policy's own action scores the episode's
    end. Writes one row per branch point; returns the number of rows."""
    d, n_act = first_obs.shape[0], actions.shape[0]
    s = np.empty(start.shape[0])
    b = np.empty(start.shape[0])
    obs = np.empty(d, np.float32)
    bobs = np.empty(d, np.float32)
    work = np.empty((5, 4))
    own = np.empty(rows_t.shape[0], np.int64)
    row = 0
    for e in range(start.shape[1]):
        s[:] = start[:, e]
        obs[:] = first_obs[:, e]
        steps, term, first_row = 0, False, row
        while steps < max_steps and not term:
            r = _decide(0, obs, dims, greater, thresholds, n_preds, n_rules)
            if steps % stride == 0:
                rows_obs[row, :] = obs
                rows_ep[row], rows_t[row], own[row] = e, steps, chosen[0, r]
                for j in range(n_act):
                    if j == own[row]:
                        continue
                    b[:] = s
                    bobs[:] = obs
                    a, n = actions[j], steps  # action j, then the policy's
                    while True:
                        # _step's dispatch, written out, as in _rollout: calling _step
                        # made branching one Acrobot policy on 100 episodes about 10 %
                        # slower (a median 255 ms against 220, AMD EPYC)
                        if task == 0:
                            bterm = _cartpole_step(b, a, bobs)
                        elif task == 1:
                            bterm = _mountain_car_step(b, a, bobs)
                        else:
                            bterm = _acrobot_step(b, a, bobs, work, two)
                        n += 1
                        if bterm or n >= max_steps:
                            break
                        br = _decide(0, bobs, dims, greater, thresholds, n_preds, n_rules)
                        a = values[0, br]
                    branch_len[row, j], branch_term[row, j] = n, bterm
                row += 1
            term = _step(task, s, values[0, r], obs, work, two)
            steps += 1
        for i in range(first_row, row):
            branch_len[i, own[i]], branch_term[i, own[i]] = steps, term
    return row


def branch_values_jit(kernel_cls, compiled: CompiledPolicies, task_id: str, seeds,
                      max_steps: int, stride: int = 1):
    """The return of every action at the states one policy visits (exact: the tasks are
    deterministic once reset).

    Runs ``compiled``'s only policy on each seed's episode; at every ``stride``-th step
    it tries each action once and follows the policy to the episode's end.

    Returns:
        ``(obs [N, D] float32, returns [N, A], episode [N], step [N])``: the observation at
        each branch point and the episode's whole return had the policy taken action
        ``a`` there (so ``returns[n, a] - returns[n, b]`` is the advantage of ``a``).

    Example:
        >>> from basil_gp.language.policy import Policy, Predicate, Rule
        >>> from basil_gp.engine.arrays import compile_policies
        >>> c = compile_policies([Policy([Rule((Predicate(2, ">", 0.0),), 1)], 0)])
        >>> obs, q, ep, t = branch_values_jit(CartPoleKernel, c, "CartPole-v1", [0], 500)
        >>> obs.shape, q.shape, q[0].tolist()  # it pushed left first and lasted 41 steps
        ((41, 4), (41, 2), [41.0, 47.0])
    """
    if compiled.n_policies != 1:
        raise ValueError(f"branch values take one policy, got {compiled.n_policies}")
    raw, first_obs = start_states(task_id, seeds)
    start = np.ascontiguousarray(kernel_cls.load(raw))
    actions = kernel_cls.action_values().astype(np.float64)
    table = compiled.action_table()  # [1, R + 1]: the action of each rule, then the fallback
    values = actions[table]
    cap = len(seeds) * (-(-max_steps // stride))
    d, n_act = kernel_cls.obs_dim, len(actions)
    rows_obs = np.empty((cap, d), np.float32)
    rows_ep, rows_t = np.empty(cap, np.int64), np.empty(cap, np.int64)
    branch_len, branch_term = np.empty((cap, n_act), np.int64), np.empty((cap, n_act), bool)
    n = 0
    if len(seeds):
        n = _branch_values(
            TASK_CODES[kernel_cls], start, np.ascontiguousarray(first_obs, np.float32),
            compiled.dims, compiled.is_greater, compiled.thresholds,
            compiled.predicate_mask.sum(axis=2).astype(np.intp),
            compiled.n_rules.astype(np.intp), values, table.astype(np.intp),
            actions, max_steps, stride,
            rows_obs, rows_ep, rows_t, branch_len, branch_term, TWO,
        )
    q = kernel_cls.returns(branch_len[:n], branch_term[:n])
    return rows_obs[:n], q, rows_ep[:n], rows_t[:n]


@_njit
def _math_sample(x, two, out):
    for i in range(x.shape[0]):
        out[0, i] = math.sin(x[i])
        out[1, i] = math.cos(x[i])
        out[2, i] = _square(x[i], two)


@functools.lru_cache(maxsize=1)
def jit_ready() -> bool:
    """Whether the compiled kernels can run here and give NumPy's bits.

    Numba must import, and its ``sin``, ``cos`` and ``x ** 2`` must give the bits of
    Gymnasium's scalar calls (:func:`~basil_gp.engine.exact.exact_math`, itself checked
    on the machine) on the sample :mod:`basil_gp.engine.exact` checks with.

    Example:
        >>> isinstance(jit_ready(), bool)
        True
    """
    if numba is None:
        return False
    from .exact import _sample, exact_math

    x, m = _sample(), exact_math()
    out = np.empty((3, x.shape[0]))
    _math_sample(x, TWO, out)
    pairs = ((0, m.sin), (1, m.cos), (1, m.math_cos), (2, m.pow2))
    return all(np.array_equal(out[row], f(x, np.empty_like(x))) for row, f in pairs)
