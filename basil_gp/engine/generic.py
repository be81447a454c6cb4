"""Evaluation of any task with a flat Box observation and Discrete actions, on
Gymnasium's own environments.

``n_envs`` copies of the task step side by side, a queue of (policy, seed) episodes
feeding them: when an episode ends, that copy alone is reset with the seed of the next
queued one, so every episode starts from ``reset(seed=seeds[i])`` exactly as a plain
step loop would, whatever the others do, and a copy with nothing left to run is not
stepped again. The policies decide for all copies at once (one batched decision a
step); rewards are summed in float64 in step order.

A worker process given a task and policies builds its own copies
(:meth:`~basil_gp.TaskSpec.make_env`; the task pickles) and keeps them for its next
call: every episode starts with ``reset(seed=...)``.
"""

from __future__ import annotations

import threading
from collections.abc import Sequence

import numpy as np

from ..base.tasks import TaskSpec, get_task
from .arrays import CompiledPolicies, PolicyBatch, extend_observations, followed_references
from .numpy_kernels import Rollout
from .steps import count


def rollout_generic(
    compiled: CompiledPolicies,
    task: str | TaskSpec,
    seeds,
    max_steps: int | None,
    *,
    n_envs: int = 32,
    details: bool = False,
    prefixes: Sequence[np.ndarray] | None = None,
    check_steps: np.ndarray | None = None,
    stop_steps: np.ndarray | None = None,
    references: Sequence[int] | None = None,
) -> Rollout | tuple[Rollout, np.ndarray]:
    """Run every policy on every seed's episode in copies of the task's Gymnasium env.

    Args:
        compiled: the policies.
        task: a task with a flat Box observation and Discrete actions.
        seeds: the reset seed of each episode.
        max_steps: the time limit (``None``: the registered one).
        n_envs: copies stepped together (fewer if there are fewer episodes).
        details: also gather observation statistics and rule counts.
        prefixes: per episode (one policy only), actions taken before the policy takes
            over: episode ``i`` steps ``prefixes[i]`` first (a replayed prefix and a
            branch), then follows the policy.
        check_steps: with ``prefixes``, a step of each episode whose observation is
            returned too (``[E, D]``), to check that a replay met the recorded state.
        stop_steps: with ``prefixes``, the step count at which each episode stops
            early (its return is then that of its first ``stop_steps[i]`` steps).
        references: for each policy, an earlier one (``-1``: none): where a policy
            picks its reference's action at every state of the reference's episode, it
            has the same episode (the env is deterministic once reset), which is not
            run again. Its steps are counted all the same, so a step budget spends as
            without.

    Example:
        >>> from basil_gp.language.policy import Policy, Predicate, Rule
        >>> from basil_gp.engine.arrays import compile_policies
        >>> c = compile_policies([Policy([Rule((Predicate(2, ">", 0.0),), 1)], 0)])
        >>> rollout_generic(c, "CartPole-v1", [0, 1], 500, n_envs=2).returns
        array([[41., 51.]])
    """
    n_pol, n_ep = compiled.n_policies, len(seeds)
    total = n_pol * n_ep
    scripted = prefixes is not None
    if prefixes is not None:  # scripted
        if n_pol != 1 or len(prefixes) != n_ep:
            raise ValueError("prefixes need one policy and one prefix per episode")
        prefix_len = np.array([len(a) for a in prefixes], dtype=np.int64)
        script = np.zeros((n_ep, max(int(prefix_len.max(initial=0)), 1)), dtype=np.int64)
        for i, a in enumerate(prefixes):
            script[i, : len(a)] = a
        checks = np.full(n_ep, -1, dtype=np.int64) if check_steps is None else check_steps
        stops = np.full(n_ep, -1, dtype=np.int64) if stop_steps is None else stop_steps
        checked = np.full((n_ep, get_task(task).obs_dim), np.nan)
    seeds = [int(s) for s in seeds]
    returns = np.zeros(total)
    lengths = np.zeros(total, dtype=np.int64)
    n_counts = n_pol * (compiled.max_rules + 1)
    counts = np.zeros(n_counts, dtype=np.int64)
    actions_of = compiled.action_table().ravel()
    if total == 0:
        d = get_task(task).obs_dim if details else 0
        empty = tuple(np.zeros((0, d)) for _ in range(3))
        result = _result(returns, lengths, n_pol, n_ep, counts, empty, details)
        return (result, checked) if scripted else result
    spec = get_task(task)
    d = spec.obs_dim
    stats = (np.zeros((total, d)), np.full((total, d), np.inf), np.full((total, d), -np.inf))
    reference = followed_references(None if scripted else references, n_pol)
    followers = np.flatnonzero(reference >= 0)
    paths: dict = {}  # item of a referenced policy -> its observations and actions
    recorded = np.zeros(n_pol, bool)
    recorded[reference[followers]] = True
    envs = env_copies(spec, min(n_envs, total), max_steps)
    try:
        for second in range(2 if len(followers) else 1):
            if not second:  # the items of the policies that follow none
                queue = np.flatnonzero(np.repeat(reference < 0, n_ep))
            else:  # the followers' items that turn away from their references' paths
                queue = _follow(compiled, reference, followers, paths, n_ep, returns,
                                lengths, stats, counts if details else None)
            if not len(queue):
                continue
            n_run = min(n_envs, len(queue))
            slot = np.arange(n_run)  # the place in the queue of each copy's item
            next_item = n_run
            ret = np.zeros(n_run)
            steps = np.zeros(n_run, dtype=np.int64)
            run = _running_stats(n_run, d)
            record: list[list] = [[] for _ in range(n_run)]  # a referenced item's (obs, action)
            # float64: a float32 observation widens exactly, and compares as Policy.act does
            obs = np.zeros((n_run, d))
            for i in range(n_run):
                obs[i] = envs[i].reset(seed=seeds[queue[i] % n_ep])[0]
            batch = PolicyBatch(compiled, queue[slot] // n_ep, d, np.float64)
            while True:
                active = slot < len(queue)
                if not active.any():
                    break
                item = queue[np.minimum(slot, len(queue) - 1)]
                ext = extend_observations(np.ascontiguousarray(obs.T))
                rules = batch.decide(ext)
                flat = batch.rule_base + rules
                if details:
                    o = obs.T
                    np.add(run[0], o, out=run[0], where=active)
                    np.minimum(run[1], o, out=run[1], where=active)
                    np.maximum(run[2], o, out=run[2], where=active)
                    counts += np.bincount(flat[active], minlength=n_counts)
                chosen = actions_of[flat]
                if scripted:
                    hit = active & (steps == checks[item])
                    if hit.any():
                        checked[item[hit]] = obs[hit]
                    forced = active & (steps < prefix_len[item])
                    if forced.any():
                        chosen = np.where(
                            forced, script[item, np.minimum(steps, script.shape[1] - 1)], chosen
                        )
                finished = []
                for i in np.flatnonzero(active):  # type: ignore[assignment]
                    if recorded[item[i] // n_ep]:
                        record[i].append((obs[i].copy(), chosen[i]))
                    ob, reward, terminated, truncated, _ = envs[i].step(int(chosen[i]))
                    obs[i] = ob
                    ret[i] += float(reward)
                    steps[i] += 1
                    if terminated or truncated or (scripted and steps[i] == stops[item[i]]):
                        finished.append(i)
                for i in finished:
                    done = item[i]
                    returns[done], lengths[done] = ret[i], steps[i]
                    for total_stat, running in zip(stats, run):
                        total_stat[done] = running[:, i]
                    if record[i]:
                        visited, picked = zip(*record[i])
                        paths[done], record[i] = (np.stack(visited), np.array(picked)), []
                    ret[i], steps[i] = 0.0, 0
                    run[0][:, i], run[1][:, i], run[2][:, i] = 0.0, np.inf, -np.inf
                    slot[i] = next_item
                    next_item += 1
                    if slot[i] < len(queue):
                        obs[i] = envs[i].reset(seed=seeds[queue[slot[i]] % n_ep])[0]
                renewed = [i for i in finished if slot[i] < len(queue)]
                if renewed:  # only those copies' columns change
                    batch.assign(np.array(renewed), queue[slot[renewed]] // n_ep)
    except BaseException:
        # a copy may be mid-episode: never reuse it
        _COPIES.pop((threading.get_ident(), spec, max_steps), None)
        for env in envs:
            env.close()
        raise
    count(lengths.sum())
    result = _result(returns, lengths, n_pol, n_ep, counts, stats, details)
    return (result, checked) if scripted else result


def _follow(compiled, reference, followers, paths, n_ep, returns, lengths, stats, counts):
    """Each follower's episodes that its reference's path decides: where it picks the
    path's action at every state, the reference's results are its own (and, with
    ``counts``, its rules' firings on the path are counted). Returns the items left to
    run."""
    left = []
    width = compiled.max_rules + 1
    for p in followers:
        for e in range(n_ep):
            item, done = p * n_ep + e, reference[p] * n_ep + e
            if done not in paths:
                left.append(item)
                continue
            obs, picked = paths[done]
            actions, rules = compiled.act(obs, np.full(len(obs), p))
            if not np.array_equal(actions, picked):
                left.append(item)
                continue
            returns[item], lengths[item] = returns[done], lengths[done]
            for stat in stats:
                stat[item] = stat[done]
            if counts is not None:
                counts += np.bincount(p * width + rules, minlength=len(counts))
    return np.array(left, dtype=np.int64)


LANDER_ENTRY_POINT = "gymnasium.envs.box2d.lunar_lander:LunarLander"
_COPIES: dict = {}  # (thread, task, time limit) -> env copies kept for the next call


def env_copies(spec: TaskSpec, n: int, max_steps: int | None) -> list:
    """``n`` copies of the task's env with time limit ``max_steps``, kept between calls
    by this thread (making a Gymnasium env can cost more than a short episode); each
    episode starts with ``reset(seed=...)``, so nothing carries over.

    Example:
        >>> from basil_gp.base.tasks import get_task
        >>> spec = get_task("CartPole-v1")
        >>> env_copies(spec, 2, 500)[0] is env_copies(spec, 3, 500)[0]
        True
    """
    copies = _COPIES.setdefault((threading.get_ident(), spec, max_steps), [])
    while len(copies) < n:
        copies.append(engine_env(spec, max_steps))
    return copies[:n]


def engine_env(spec: TaskSpec, max_steps: int | None):
    """A new env of ``spec`` with time limit ``max_steps``, for the engine to step:
    :meth:`TaskSpec.make_env`, except that Gymnasium's LunarLander is made as
    :class:`~basil_gp.engine.fast_lander.FastLunarLander` (the same steps, exactly, in
    less time) where that is exact.

    Example:
        >>> from basil_gp.base.tasks import get_task
        >>> type(engine_env(get_task("CartPole-v1"), 10).unwrapped).__name__
        'CartPoleEnv'
    """
    if _entry_point(spec) == LANDER_ENTRY_POINT:
        from . import fast_lander  # needs Box2D, as the env does

        if fast_lander.copied():
            return fast_lander.make_env(spec, max_steps)
    return spec.make_env(max_episode_steps=max_steps)


def _entry_point(spec: TaskSpec):
    """The registered entry point of ``spec``'s id (``None`` for a callable task)."""
    if spec.factory is not None:
        return None
    import gymnasium as gym

    try:
        return gym.spec(spec.id).entry_point
    except gym.error.Error:
        return None


def _running_stats(n_envs: int, d: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return (np.zeros((d, n_envs)), np.full((d, n_envs), np.inf), np.full((d, n_envs), -np.inf))


def _result(returns, lengths, n_pol, n_ep, counts, stats, details) -> Rollout:
    shape = (n_pol, n_ep)
    out = Rollout(returns=returns.reshape(shape), lengths=lengths.reshape(shape))
    if details:
        d = stats[0].shape[1]
        out.state_sum, out.state_min, out.state_max = (s.reshape(shape + (d,)) for s in stats)
        out.rule_counts = counts.reshape(n_pol, len(counts) // max(n_pol, 1))
    return out
