"""Action values on any task, by replaying an episode's action prefix and branching.

A Gymnasium environment reset with a seed is deterministic, the random draws its
``step`` makes included (``self.np_random`` is seeded by ``reset``), so the return of
taking action ``a`` at step ``t`` of a policy's episode and following the policy after
is exact for that seed: reset with the seed, step the episode's first ``t`` actions,
take ``a``, follow the policy. All branches run together in a Gymnasium vector
environment (:func:`~basil_gp.engine.generic.rollout_generic` with scripted prefixes).
Each branch also checks the observation its replay reached at step ``t`` against the
recorded one; an env that differs is not deterministic, and its values are then
one-sample estimates (``BranchValues.exact`` is ``False``).
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence

import numpy as np

from ..base.tasks import TaskSpec, get_task
from ..language.policy import Policy
from .arrays import compile_policies
from .generic import env_copies, rollout_generic
from .steps import count

GENERIC_BATCH = 32  # environment copies stepped together


class NotDeterministicWarning(UserWarning):
    """An env's replay from the same seed and actions did not meet the recorded state."""


def branch_generic(
    policy: Policy,
    task: str | TaskSpec,
    seeds: Sequence[int],
    *,
    max_steps: int,
    stride: int = 1,
    max_points: int | None = None,
    hold: int = 1,
    horizon: int | None = None,
    n_envs: int = GENERIC_BATCH,
    map: Callable = map,
    chunk: int = 1,
):
    """The return of every action at the states ``policy`` visits, on Gymnasium's envs.

    Args:
        policy: the policy followed before and after each branch.
        task: any task with a flat Box observation and Discrete actions.
        seeds: one episode per reset seed.
        max_steps: the episodes' time limit.
        stride: branch at every ``stride``-th step.
        max_points: at most this many branch points per episode, spread evenly over it
            (long episodes are sampled); ``None``: every ``stride``-th step.
        hold: a branch takes its action for ``hold`` steps before the policy takes
            over (1: one step, the advantage of a single decision). The policy's own
            action is not branched: its value is the policy followed (``follow``),
            which is what the policy does where it pulses an action, and costs no
            steps.
        horizon: a branch stops ``horizon`` steps after its held action (its value is
            then the return up to there: cheaper, and less noisy where what follows is
            chaotic); ``None``: at the episode's end.
        n_envs: environment copies stepped together.
        map: a ``map``-like callable; chunks of ``chunk`` episodes are its jobs.
        chunk: episodes per job.

    Returns:
        ``(obs [N, D], returns [N, A], episode [N], step [N], weight [N], exact,
        follow [N])``: ``returns[n, a]`` is the episode's return had it taken ``a`` at
        point ``n`` (``follow[n]`` at the policy's own action); ``weight[n]`` how many
        of the episode's steps point ``n`` stands for; ``follow[n]`` the return had
        the policy just followed its rules there (counted to where the branches stop).
    """
    spec = get_task(task)
    seeds = [int(s) for s in seeds]
    jobs = [
        (policy, spec, seeds[i : i + chunk], max_steps, stride, max_points, hold, horizon,
         n_envs)
        for i in range(0, len(seeds), max(chunk, 1))
    ]
    parts = list(map(branch_job, jobs))
    d = spec.obs_dim
    if not parts:
        empty = np.zeros(0)
        return (np.zeros((0, d)), np.zeros((0, spec.n_actions)), empty.astype(np.int64),
                empty.astype(np.int64), empty, True, empty)
    offsets = np.cumsum([0] + [len(job[2]) for job in jobs])
    obs = np.concatenate([p[0] for p in parts])
    returns = np.concatenate([p[1] for p in parts])
    episode = np.concatenate([p[2] + off for p, off in zip(parts, offsets)])
    step = np.concatenate([p[3] for p in parts])
    weight = np.concatenate([p[4] for p in parts])
    exact = all(p[5] for p in parts)
    follow = np.concatenate([p[6] for p in parts])
    if not exact:
        warnings.warn(
            f"{spec.id} is not deterministic once reset: replaying an episode's actions "
            "from its seed did not reach the same states, so these action values are "
            "one-sample estimates, not exact",
            NotDeterministicWarning,
            stacklevel=2,
        )
    return obs, returns, episode, step, weight, exact, follow


def branch_job(job: tuple):
    """Branch values of one chunk of episodes (a module-level function, so it pickles)."""
    policy, spec, seeds, max_steps, stride, max_points, hold, horizon, n_envs = job
    n_act = spec.n_actions
    records = [record_episode(policy, spec, seed, max_steps) for seed in seeds]
    obs_rows, episode, step, weight, own, follow = [], [], [], [], [], []  # type: ignore[var-annotated]
    item_seeds, prefixes, checks, stops, cells = [], [], [], [], []
    for e, (obs, actions, rewards) in enumerate(records):
        points = branch_points(len(actions), stride, max_points)
        if len(points) == 0:
            continue
        base = len(obs_rows)
        obs_rows.extend(obs[points])
        episode.extend([e] * len(points))
        step.extend(points.tolist())
        every = -(-len(actions) // stride)  # the points without sampling
        w = stride if len(points) == every else len(actions) / len(points)
        weight.extend([w] * len(points))
        sums = [0.0]
        for r in rewards:  # in step order, as every rollout sums
            sums.append(sums[-1] + r)
        own.extend(int(actions[t]) for t in points)
        end = len(rewards)
        follow.extend(sums[end if horizon is None else min(end, t + hold + horizon)]
                      for t in points)
        for k, t in enumerate(points):
            for a in range(n_act):
                if a == actions[t]:  # its value is the policy followed: recorded
                    continue
                item_seeds.append(seeds[e])
                prefixes.append(np.concatenate([actions[:t], np.full(hold, a, np.int64)]))
                checks.append(t)
                stops.append(-1 if horizon is None else t + hold + horizon)
                cells.append((base + k, a))
    n = len(obs_rows)
    q = np.zeros((n, n_act))
    q[np.arange(n), own] = follow
    exact = True
    if prefixes:
        compiled = compile_policies([policy])
        run, reached = rollout_generic(  # type: ignore[misc]
            compiled, spec, item_seeds, max_steps, n_envs=n_envs, prefixes=prefixes,
            check_steps=np.array(checks, dtype=np.int64),
            stop_steps=np.array(stops, dtype=np.int64),
        )
        rows, acts = np.array(cells).T
        q[rows, acts] = run.returns[0]
        recorded = np.array([records[episode[r]][0][step[r]] for r in rows], dtype=np.float64)
        exact = bool(np.array_equal(reached, recorded, equal_nan=True))
    d = spec.obs_dim
    obs_arr = np.array(obs_rows).reshape(n, d)
    return (obs_arr, q, np.array(episode, np.int64), np.array(step, np.int64),
            np.array(weight, np.float64), exact, np.array(follow, np.float64))


def record_episode(policy: Policy, spec: TaskSpec, seed: int, max_steps: int):
    """``(obs [L, D], actions [L], rewards [L])`` of one episode from ``reset(seed=seed)``.

    Example:
        >>> from basil_gp import parse
        >>> from basil_gp.base.tasks import get_task
        >>> obs, actions, rewards = record_episode(parse("if s[2] > 0 then 1 else 0"),
        ...                                        get_task("CartPole-v1"), 0, 500)
        >>> obs.shape, int(actions[0]), float(rewards.sum())
        ((41, 4), 0, 41.0)
    """
    env = env_copies(spec, 1, max_steps)[0]  # the copies the branches step, kept
    ob, _ = env.reset(seed=int(seed))
    obs, actions, rewards = [], [], []
    while True:
        a = policy.act(ob)
        obs.append(ob)
        actions.append(a)
        ob, reward, terminated, truncated, _ = env.step(a)
        rewards.append(float(reward))
        if terminated or truncated:
            break
    count(len(actions))
    return (np.array(obs), np.array(actions, dtype=np.int64), np.array(rewards))


def branch_points(length: int, stride: int, max_points: int | None) -> np.ndarray:
    """The steps of an episode of ``length`` steps that are branched on.

    Example:
        >>> branch_points(10, 3, None).tolist(), branch_points(1000, 1, 4).tolist()
        ([0, 3, 6, 9], [0, 333, 666, 999])
    """
    points = np.arange(0, length, stride, dtype=np.int64)
    if max_points is not None and len(points) > max_points:
        picks = np.linspace(0, len(points) - 1, max_points).round().astype(np.int64)
        points = points[np.unique(picks)]
    return points
