"""The plain Gymnasium step loop every engine result is checked against.

One environment, one episode at a time, :meth:`Policy.act <basil_gp.Policy.act>` on each
observation: slow, obviously right, and what :func:`~basil_gp.engine.rollouts` must equal.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..language.policy import Policy


@dataclass(frozen=True)
class Episode:
    """One reference episode: return, length, observation statistics, rule counts.

    ``rule_counts[i]`` counts the steps rule ``i`` fired; the last entry the fallback.
    """

    ret: float
    length: int
    state_mean: np.ndarray
    state_min: np.ndarray
    state_max: np.ndarray
    rule_counts: np.ndarray


def reference_episode(policy: Policy, env, seed: int) -> Episode:
    """Run one episode of ``policy`` in ``env`` (a ``gymnasium.make`` environment).

    Example:
        >>> import gymnasium as gym
        >>> from basil_gp.language.policy import Policy, Predicate, Rule
        >>> p = Policy([Rule((Predicate(2, ">", 0.0),), 1)], fallback=0)
        >>> reference_episode(p, gym.make("CartPole-v1"), seed=0).ret
        41.0
    """
    obs, _ = env.reset(seed=seed)
    ret, seen = 0.0, []
    counts = np.zeros(len(policy) + 1, dtype=np.int64)
    while True:
        seen.append(np.asarray(obs, dtype=np.float64))
        rule = policy.firing_rule(obs)
        counts[len(policy) if rule is None else rule] += 1
        obs, reward, terminated, truncated, _ = env.step(policy.act(obs))
        ret += float(reward)
        if terminated or truncated:
            break
    states = np.array(seen)
    total = np.zeros(states.shape[1])
    for row in states:  # summed in step order, as the engine does
        total += row
    return Episode(ret, len(states), total / len(states), states.min(0), states.max(0), counts)


def reference_returns(policies, task, seeds) -> np.ndarray:
    """``[P, E]`` returns of the plain step loop (see :func:`reference_episode`).

    Example:
        >>> from basil_gp.language.policy import Policy, Predicate, Rule
        >>> p = Policy([Rule((Predicate(2, ">", 0.0),), 1)], fallback=0)
        >>> reference_returns([p], "CartPole-v1", [0, 1])
        array([[41., 51.]])
    """
    from ..base.tasks import get_task

    env = get_task(task).make_env()
    try:
        return np.array(
            [[reference_episode(p, env, int(s)).ret for s in seeds] for p in policies],
            dtype=np.float64,
        ).reshape(len(policies), len(seeds))
    finally:
        env.close()
