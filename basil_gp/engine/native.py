"""The batched rollout loop of the native kernels.

All policies x episodes are one queue of environments. Up to ``capacity`` of them run
side by side as whole arrays (one row per state variable); every few steps the finished
ones are dropped (compaction) and the free places refilled from the queue, so the arrays
stay full and short-lived episodes cost no masked work. The queue is ordered by policy
size, so the environments running together have similar predicate counts and the
per-step decision pads little.

An episode ends when the kernel reports termination or after ``max_steps`` steps (the
``TimeLimit`` of the registered spec). Environments that ended keep being stepped until
the next compaction; their counters are frozen, so this wastes a little work but changes
no result.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .acrobot import AcrobotKernel
from .cartpole import CartPoleKernel
from .compiled import CompiledPolicies, PolicyBatch, extend_observations
from .mountain_car import MountainCarKernel
from .starts import start_states

KERNELS = {
    "CartPole-v1": CartPoleKernel,
    "CartPole-v0": CartPoleKernel,
    "MountainCar-v0": MountainCarKernel,
    "Acrobot-v1": AcrobotKernel,
}
CHECK_EVERY = 2  # steps between looks at how many environments ended
COMPACT_FRACTION = 8  # compact once 1/8 of the running environments ended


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


def native_kernel(task_id: str):
    """The kernel class for ``task_id``, or ``None`` when there is none.

    A kernel is used only while the id is still registered with Gymnasium's own class
    and no extra arguments (a re-registered id goes the generic way).

    Example:
        >>> native_kernel("CartPole-v1").__name__, native_kernel("Pendulum-v1")
        ('CartPoleKernel', None)
    """
    import gymnasium as gym

    kernel = KERNELS.get(task_id)
    if kernel is None:
        return None
    spec = gym.spec(task_id)
    if spec.entry_point != kernel.entry_point or spec.kwargs:
        return None
    return kernel


class _Stats:
    """Per-environment sums, minima and maxima of the observations acted on."""

    def __init__(self, n_items: int, obs_dim: int, n_counts: int):
        self.sum = np.zeros((n_items, obs_dim))
        self.min = np.full((n_items, obs_dim), np.inf, dtype=np.float32)
        self.max = np.full((n_items, obs_dim), -np.inf, dtype=np.float32)
        self.counts = np.zeros(n_counts, dtype=np.int64)
        self.run_sum = np.zeros((obs_dim, 0))
        self.run_min = np.zeros((obs_dim, 0), dtype=np.float32)
        self.run_max = np.zeros((obs_dim, 0), dtype=np.float32)

    def retire(self, items: np.ndarray, done: np.ndarray) -> None:
        self.sum[items] = self.run_sum[:, done].T
        self.min[items] = self.run_min[:, done].T
        self.max[items] = self.run_max[:, done].T

    def regroup(self, keep: np.ndarray, n_new: int) -> None:
        d = self.run_sum.shape[0]
        self.run_sum = np.concatenate([self.run_sum[:, keep], np.zeros((d, n_new))], axis=1)
        self.run_min = np.concatenate(
            [self.run_min[:, keep], np.full((d, n_new), np.inf, np.float32)], axis=1
        )
        self.run_max = np.concatenate(
            [self.run_max[:, keep], np.full((d, n_new), -np.inf, np.float32)], axis=1
        )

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
        >>> from basil_gp.policy import Policy, Predicate, Rule
        >>> from basil_gp.engine.compiled import compile_policies
        >>> c = compile_policies([Policy([Rule((Predicate(2, ">", 0.0),), 1)], 0)])
        >>> rollout_native(CartPoleKernel, c, "CartPole-v1", [0, 1], 500, capacity=64).returns
        array([[41., 51.]])
    """
    n_pol, n_ep = compiled.n_policies, len(seeds)
    total = n_pol * n_ep
    kernel = kernel_cls(max(1, min(capacity, total)))
    raw, first_obs = start_states(task_id, seeds)
    start = kernel.load(raw)
    first_obs = first_obs.astype(np.float32)
    d = kernel.obs_dim
    table = kernel.action_values()[compiled.action_table()].ravel()
    queue = np.argsort(np.repeat(compiled.n_slots, n_ep), kind="stable")
    lengths = np.zeros(total, dtype=np.int64)
    terminated = np.zeros(total, dtype=bool)
    stats = _Stats(total, d, n_pol * (compiled.max_rules + 1)) if details else None

    items = np.zeros(0, dtype=np.intp)
    state = np.zeros((start.shape[0], 0))
    obs = np.zeros((2 * d, 0), dtype=np.float32)
    steps = np.zeros(0, dtype=np.int32)
    alive = np.zeros(0, dtype=bool)
    pos, t, rebuild = 0, 0, True
    with np.errstate(all="ignore"):  # ended environments may drift out of range
        while True:
            if rebuild:
                done = ~alive | (steps >= max_steps)
                finished = items[done]
                lengths[finished] = np.minimum(steps[done], max_steps)
                terminated[finished] = ~alive[done] & (steps[done] <= max_steps)
                if stats is not None:
                    stats.retire(finished, done)
                keep = ~done
                new = queue[pos : pos + capacity - int(keep.sum())]
                pos += len(new)
                if not keep.any() and not len(new):
                    break
                episode = new % n_ep
                items = np.concatenate([items[keep], new])
                state = np.concatenate([state[:, keep], start[:, episode]], axis=1)
                obs = extend_observations(
                    np.concatenate([obs[:d, keep], first_obs[:, episode]], axis=1)
                )
                steps = np.concatenate([steps[keep], np.zeros(len(new), np.int32)])
                alive = np.concatenate([alive[keep], np.ones(len(new), bool)])
                if stats is not None:
                    stats.regroup(keep, len(new))
                batch = PolicyBatch(compiled, items // n_ep, d)
                n = len(items)
                term, running = np.empty(n, bool), np.empty(n, bool)
                flat, value = np.empty(n, np.intp), np.empty(n)
                rebuild = False
            rules = batch.decide(obs)
            np.add(batch.rule_base, rules, out=flat)
            np.take(table, flat, out=value)
            if stats is not None:
                np.less(steps, max_steps, out=running)
                np.logical_and(running, alive, out=running)
                stats.record(obs[:d], running, flat)
            kernel.step(state, value, obs[:d], term)
            np.negative(obs[:d], out=obs[d:])
            np.add(steps, alive, out=steps)
            np.greater(alive, term, out=alive)  # alive and not terminated
            t += 1
            if t % CHECK_EVERY == 0:
                np.less(steps, max_steps, out=running)
                np.logical_and(running, alive, out=running)
                n_done = n - int(np.count_nonzero(running))
                rebuild = n_done * COMPACT_FRACTION >= n
    shape = (n_pol, n_ep)
    out = Rollout(
        returns=kernel.returns(lengths, terminated).reshape(shape),
        lengths=lengths.reshape(shape),
    )
    if stats is not None:
        out.state_sum = stats.sum.reshape(shape + (d,))
        out.state_min = stats.min.reshape(shape + (d,))
        out.state_max = stats.max.reshape(shape + (d,))
        out.rule_counts = stats.counts.reshape(n_pol, compiled.max_rules + 1)
    return out
