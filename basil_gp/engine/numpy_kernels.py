"""The batched rollout loop of the native kernels as NumPy array code (``backend="numpy"``).

(Where Numba runs, :mod:`basil_gp.engine.numba_kernels` runs the same kernels compiled instead.)

All policies x episodes are one queue of environments. Up to ``capacity`` of them run
side by side as whole arrays (one column per environment, one row per state variable).
Every few steps the slots of finished episodes are handed the next queued ones, column
by column, so the arrays stay full without being rebuilt; once the queue is empty they
shrink to the running environments whenever half have ended. The queue is ordered by
policy size, so the environments running together have similar predicate counts and
the per-step decision pads little.

An episode ends when the kernel reports termination or after ``max_steps`` steps (the
``TimeLimit`` of the registered spec). An environment that ended keeps being stepped
until its slot is reused or dropped; its counters are frozen, so this wastes a little
work but changes no result.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..base.tasks import PROFILES
from .acrobot import AcrobotKernel
from .arrays import CompiledPolicies, PolicyBatch
from .cartpole import CartPoleKernel
from .mountain_car import MountainCarKernel
from .starts import start_states

# The kernels by the name a task's profile gives (TaskProfile.kernel)
KERNELS: dict[str, Any] = {
    "cartpole": CartPoleKernel,
    "mountain_car": MountainCarKernel,
    "acrobot": AcrobotKernel,
}
CHECK_EVERY = 2  # steps between looks at how many environments ended
REFILL_FRACTION = 16  # refill once 1/16 of the slots are free
SHRINK_FRACTION = (2, 1)  # with the queue empty, shrink once running * 2 <= slots


@dataclass
class Rollout:
    """Raw results of a batched rollout, ``[P, E]`` per episode.

    ``state_sum`` / ``state_min`` / ``state_max`` ``[P, E, D]`` and ``rule_counts``
    ``[P, R + 1]`` are filled only when details were asked for.
    """

    returns: np.ndarray
    lengths: np.ndarray
    state_sum: np.ndarray | None = None
    state_min: np.ndarray | None = None
    state_max: np.ndarray | None = None
    rule_counts: np.ndarray | None = None


def native_kernel(task):
    """The kernel class for ``task`` (an id or a ``TaskSpec``), the one its profile
    names (:attr:`basil_gp.base.tasks.TaskProfile.kernel`), or ``None`` when there is none.

    A kernel is used only while the id is still registered with Gymnasium's own class
    and no extra arguments (a re-registered id, keyword arguments or a callable task go
    the generic way).

    Example:
        >>> native_kernel("CartPole-v1").__name__, native_kernel("Pendulum-v1")
        ('CartPoleKernel', None)
    """
    import gymnasium as gym

    if not isinstance(task, str):
        if task.is_custom:
            return None
        task = task.id
    profile = PROFILES.get(task)
    kernel = KERNELS.get(profile.kernel) if profile is not None and profile.kernel else None
    if kernel is None:
        return None
    spec = gym.spec(task)
    if spec.entry_point != kernel.entry_point or spec.kwargs:
        return None
    return kernel


class _Stats:
    """Per-environment sums, minima and maxima of the observations acted on."""

    def __init__(self, n_items: int, obs_dim: int, n_counts: int, n_slots: int):
        self.sum = np.zeros((n_items, obs_dim))
        self.min = np.full((n_items, obs_dim), np.inf, dtype=np.float32)
        self.max = np.full((n_items, obs_dim), -np.inf, dtype=np.float32)
        self.counts = np.zeros(n_counts, dtype=np.int64)
        self.run_sum = np.zeros((obs_dim, n_slots))
        self.run_min = np.full((obs_dim, n_slots), np.inf, dtype=np.float32)
        self.run_max = np.full((obs_dim, n_slots), -np.inf, dtype=np.float32)

    def retire(self, items: np.ndarray, done: np.ndarray) -> None:
        self.sum[items] = self.run_sum[:, done].T
        self.min[items] = self.run_min[:, done].T
        self.max[items] = self.run_max[:, done].T

    def reset(self, slots: np.ndarray) -> None:
        self.run_sum[:, slots] = 0.0
        self.run_min[:, slots] = np.inf
        self.run_max[:, slots] = -np.inf

    def shrink(self, keep: np.ndarray) -> None:
        self.run_sum = np.ascontiguousarray(self.run_sum[:, keep])
        self.run_min = np.ascontiguousarray(self.run_min[:, keep])
        self.run_max = np.ascontiguousarray(self.run_max[:, keep])

    def record(self, obs: np.ndarray, counted: np.ndarray, flat_rules: np.ndarray) -> None:
        np.add(self.run_sum, obs, out=self.run_sum, where=counted)
        np.minimum(self.run_min, obs, out=self.run_min, where=counted)
        np.maximum(self.run_max, obs, out=self.run_max, where=counted)
        self.counts += np.bincount(flat_rules[counted], minlength=len(self.counts))


def rollout_native(
    kernel_cls,
    compiled: CompiledPolicies,
    task_id: str,
    seeds,
    max_steps: int,
    *,
    capacity: int,
    details: bool = False,
) -> Rollout:
    """Run every policy on every seed's episode with a native kernel.

    Example:
        >>> from basil_gp.language.policy import Policy, Predicate, Rule
        >>> from basil_gp.engine.arrays import compile_policies
        >>> c = compile_policies([Policy([Rule((Predicate(2, ">", 0.0),), 1)], 0)])
        >>> rollout_native(CartPoleKernel, c, "CartPole-v1", [0, 1], 500, capacity=64).returns
        array([[41., 51.]])
    """
    n_pol, n_ep = compiled.n_policies, len(seeds)
    total = n_pol * n_ep
    n_counts = n_pol * (compiled.max_rules + 1)
    if total == 0:
        stats = _Stats(0, kernel_cls.obs_dim, n_counts, 0) if details else None
        empty = np.zeros(0, np.int64)
        return _result(kernel_cls, compiled, empty, empty.astype(bool), stats, n_pol, n_ep)
    n = max(1, min(capacity, total))
    kernel = kernel_cls(n)
    raw, first_obs = start_states(task_id, seeds)
    start = kernel.load(raw)
    first_obs = first_obs.astype(np.float32)
    d = kernel.obs_dim
    table = kernel.action_values()[compiled.action_table()].ravel()
    queue = np.argsort(np.repeat(compiled.n_slots, n_ep), kind="stable")  # small K first
    queue_k = compiled.n_slots[queue // n_ep]  # ascending
    lengths = np.zeros(total, dtype=np.int64)
    terminated = np.zeros(total, dtype=bool)
    stats = _Stats(total, d, n_counts, n) if details else None

    # Every slot (column) holds one environment; a finished one's slot gets the next
    # queued episode. Once the queue is empty, the arrays shrink to the running ones.
    items = queue[:n].copy()
    pos = n
    episode = items % n_ep
    state = np.ascontiguousarray(start[:, episode])
    obs = np.empty((2 * d, n), dtype=np.float32)  # [s, -s]; -s is filled before each step
    obs[:d] = first_obs[:, episode]
    steps = np.zeros(n, dtype=np.int32)
    alive = np.ones(n, dtype=bool)
    batch = PolicyBatch(compiled, items // n_ep, d, finite=True, min_slots=queue_k[n - 1])
    add, greater, less, negative = np.add, np.greater, np.less, np.negative
    t = 0
    with np.errstate(all="ignore"):  # ended environments may drift out of range
        while True:
            obs_pos, obs_neg = obs[:d], obs[d:]
            term, running = np.empty(n, bool), np.empty(n, bool)
            flat, value = np.empty(n, np.intp), np.empty(n)
            limit = np.array(max_steps, dtype=np.int32)
            while True:
                negative(obs_pos, obs_neg)
                rules = batch.decide(obs)
                add(batch.rule_base, rules, flat)
                table.take(flat, 0, value, "wrap")
                if stats is not None:
                    less(steps, limit, running)
                    np.logical_and(running, alive, running)
                    stats.record(obs_pos, running, flat)
                kernel.step(state, value, obs_pos, term)
                add(steps, alive, steps)
                greater(alive, term, alive)  # alive and not terminated
                t += 1
                if t % CHECK_EVERY:
                    continue
                less(steps, limit, running)
                np.logical_and(running, alive, running)
                n_running = int(np.count_nonzero(running))
                if pos < total:
                    if (n - n_running) * REFILL_FRACTION >= n:
                        break
                elif n_running * SHRINK_FRACTION[0] <= n * SHRINK_FRACTION[1]:
                    break
            # retire the finished environments
            done = ~running & (items >= 0)
            finished = items[done]
            lengths[finished] = np.minimum(steps[done], max_steps)
            terminated[finished] = ~alive[done] & (steps[done] <= max_steps)
            if stats is not None:
                stats.retire(finished, done)
            items[done] = -1
            if pos < total:  # refill the free slots from the queue
                free = np.flatnonzero(~running)
                new = queue[pos : pos + len(free)]
                pos += len(new)
                slots = free[: len(new)]
                episode = new % n_ep
                items[slots] = new
                state[:, slots] = start[:, episode]
                obs[:d, slots] = first_obs[:, episode]
                steps[slots] = 0
                alive[slots] = True
                batch.assign(slots, new // n_ep, reserve=queue_k[min(pos + n, total) - 1])
                if stats is not None:
                    stats.reset(slots)
                continue
            if n_running == 0:
                break
            keep = running  # shrink to the running environments
            n = n_running
            items, steps, alive = items[keep], steps[keep], alive[keep]
            state = np.ascontiguousarray(state[:, keep])
            obs = np.ascontiguousarray(obs[:, keep])
            batch = PolicyBatch(compiled, items // n_ep, d, finite=True)
            if stats is not None:
                stats.shrink(keep)
    return _result(kernel_cls, compiled, lengths, terminated, stats, n_pol, n_ep)


def _result(kernel_cls, compiled, lengths, terminated, stats, n_pol, n_ep) -> Rollout:
    shape = (n_pol, n_ep)
    out = Rollout(
        returns=kernel_cls.returns(lengths, terminated).reshape(shape),
        lengths=lengths.reshape(shape),
    )
    if stats is not None:
        d = stats.sum.shape[1]
        out.state_sum = stats.sum.reshape(shape + (d,))
        out.state_min = stats.min.reshape(shape + (d,))
        out.state_max = stats.max.reshape(shape + (d,))
        out.rule_counts = stats.counts.reshape(n_pol, compiled.max_rules + 1)
    return out
