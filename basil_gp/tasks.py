"""What basil-gp knows about a task: spaces, names, limits and threshold sets.

The table of names is plain data; Gymnasium is imported only when a spec is built.
"""

from __future__ import annotations

import difflib
import functools
import math
from dataclasses import dataclass

import numpy as np

from .errors import PolicyTaskError, TaskError

# Variable and action names from Gymnasium's documentation, plus the useful range of
# each variable as (low, high, step) for the threshold sets.
_KNOWN: dict[str, dict] = {
    "CartPole-v1": dict(
        obs_names=("cart_position", "cart_velocity", "pole_angle", "pole_angular_velocity"),
        action_names=("push_left", "push_right"),
        ranges=((-2.4, 2.4, 0.24), (-2.0, 2.0, 0.2), (-0.2, 0.2, 0.02), (-3.0, 3.0, 0.3)),
        max_return=500.0,
    ),
    "MountainCar-v0": dict(
        obs_names=("position", "velocity"),
        action_names=("accelerate_left", "dont_accelerate", "accelerate_right"),
        ranges=((-1.2, 0.6, 0.05), (-0.07, 0.07, 0.0025)),
        max_return=None,
    ),
    "Acrobot-v1": dict(
        obs_names=(
            "cos_theta1",
            "sin_theta1",
            "cos_theta2",
            "sin_theta2",
            "angular_velocity_theta1",
            "angular_velocity_theta2",
        ),
        action_names=("negative_torque", "no_torque", "positive_torque"),
        ranges=(  # cos/sin without the bounds +-1, where a predicate never (or always) holds
            (-0.9, 0.9, 0.1),
            (-0.9, 0.9, 0.1),
            (-0.9, 0.9, 0.1),
            (-0.9, 0.9, 0.1),
            (-12.0, 12.0, 1.0),
            (-28.0, 28.0, 2.0),
        ),
        max_return=None,
    ),
    "LunarLander-v3": dict(
        obs_names=(
            "x",
            "y",
            "vx",
            "vy",
            "angle",
            "angular_velocity",
            "left_leg_contact",
            "right_leg_contact",
        ),
        action_names=("noop", "fire_left", "fire_main", "fire_right"),
        # Covering the 1st to 99th percentiles of the states Gymnasium's heuristic lander
        # visits, on steps fine enough for control (issue 9).
        ranges=(
            (-1.0, 1.0, 0.05),
            (-0.1, 1.5, 0.05),
            (-1.0, 1.0, 0.05),
            (-1.5, 0.5, 0.05),
            (-0.5, 0.5, 0.02),
            (-1.0, 1.0, 0.05),
            (0.5, 0.5, 1.0),
            (0.5, 0.5, 1.0),
        ),
        max_return=None,
    ),
}


@dataclass(frozen=True)
class TaskSpec:
    """Everything the language, the engine and the operators need to know of a task.

    Attributes:
        id: the Gymnasium id, e.g. ``"CartPole-v1"``.
        obs_dim: number of state variables.
        n_actions: number of discrete actions.
        obs_low, obs_high: observation bounds (may be infinite).
        obs_names, action_names: documented names, or ``None`` for ``s[i]`` / integers only.
        reward_threshold: the "solved" mark from the Gymnasium spec, or ``None``.
        max_episode_steps: the time limit, or ``None``.
        max_return: the best possible return where one is known (CartPole-v1: 500).
        ranges: per variable ``(low, high, step)`` of its useful range, or ``None``.

    Example:
        >>> spec = get_task("CartPole-v1")
        >>> spec.obs_dim, spec.n_actions, spec.max_episode_steps
        (4, 2, 500)
        >>> spec.obs_names[2], spec.action_names[1]
        ('pole_angle', 'push_right')
    """

    id: str
    obs_dim: int
    n_actions: int
    obs_low: tuple[float, ...]
    obs_high: tuple[float, ...]
    obs_names: tuple[str, ...] | None = None
    action_names: tuple[str, ...] | None = None
    reward_threshold: float | None = None
    max_episode_steps: int | None = None
    max_return: float | None = None
    ranges: tuple[tuple[float, float, float], ...] | None = None

    def variable_name(self, dim: int) -> str:
        """The documented name of variable ``dim``, else ``s[dim]``."""
        if self.obs_names is not None and 0 <= dim < len(self.obs_names):
            return self.obs_names[dim]
        return f"s[{dim}]"

    def action_name(self, action: int) -> str:
        """The documented name of ``action``, else the integer as text."""
        if self.action_names is not None and 0 <= action < len(self.action_names):
            return self.action_names[action]
        return str(action)


def get_task(task: str | TaskSpec) -> TaskSpec:
    """The :class:`TaskSpec` of a Gymnasium id (cached); a spec passes through.

    Raises:
        TaskError: an unknown id (with close matches), or spaces basil-gp does not
            support (it needs a flat ``Box`` observation and a ``Discrete`` action).

    Example:
        >>> get_task("MountainCar-v0").reward_threshold
        -110.0
    """
    if isinstance(task, TaskSpec):
        return task
    if not isinstance(task, str):
        raise TaskError(f"a task is a Gymnasium id such as 'CartPole-v1', got {task!r}")
    return _spec_for(task)


@functools.cache
def _spec_for(task_id: str) -> TaskSpec:
    import gymnasium as gym

    try:
        gym_spec = gym.spec(task_id)
    except Exception:
        ids = list(gym.registry.keys())
        close = difflib.get_close_matches(task_id, ids, n=3, cutoff=0.5)
        hint = f" Did you mean {', '.join(repr(c) for c in close)}?" if close else ""
        raise TaskError(f"unknown task id {task_id!r}.{hint}") from None
    try:
        env = gym.make(task_id)
    except (ImportError, gym.error.DependencyNotInstalled) as exc:
        # Gymnasium's DependencyNotInstalled is not an ImportError
        raise TaskError(_missing_extra_message(task_id, exc)) from None
    except Exception as exc:  # pragma: no cover - environment constructors vary
        raise TaskError(f"cannot create {task_id!r}: {exc}") from None
    try:
        obs_space, act_space = env.observation_space, env.action_space
    finally:
        env.close()
    if not isinstance(act_space, gym.spaces.Discrete):
        raise TaskError(
            f"{task_id} has a {type(act_space).__name__} action space; basil-gp supports "
            "tasks with a Discrete action space and a flat Box observation."
        )
    if not isinstance(obs_space, gym.spaces.Box) or len(obs_space.shape) != 1:
        raise TaskError(
            f"{task_id} has a {obs_space} observation space; basil-gp supports tasks with a "
            "flat (1-D) Box observation, not images, and a Discrete action space."
        )
    known = _KNOWN.get(task_id, {})
    n_actions = int(act_space.n)
    if int(act_space.start) != 0:
        raise TaskError(f"{task_id} numbers its actions from {act_space.start}; basil-gp needs 0.")
    return TaskSpec(
        id=task_id,
        obs_dim=int(obs_space.shape[0]),
        n_actions=n_actions,
        obs_low=tuple(float(x) for x in obs_space.low),
        obs_high=tuple(float(x) for x in obs_space.high),
        obs_names=known.get("obs_names"),
        action_names=known.get("action_names"),
        reward_threshold=gym_spec.reward_threshold,
        max_episode_steps=gym_spec.max_episode_steps,
        max_return=known.get("max_return"),
        ranges=known.get("ranges"),
    )


def _missing_extra_message(task_id: str, exc: Exception) -> str:
    if "box2d" in str(exc).lower():
        return (
            f"{task_id} needs Box2D, which is not installed; install the box2d extra: "
            'pip install "basil-gp[box2d]" (that is, gymnasium[box2d])'
        )
    return f"{task_id} needs a package that is not installed: {exc}"


def threshold_sets(
    task: str | TaskSpec, n: int = 21, *, seed: int = 0, episodes: int = 20
) -> tuple[tuple[float, ...], ...]:
    """Per state variable, the sorted values a predicate threshold may take.

    Known tasks use their documented useful ranges; other tasks use the observation
    bounds where finite and sensible, otherwise the range seen in short random rollouts
    (1st to 99th percentile). Values are evenly spaced on a round step.

    Example:
        >>> sets = threshold_sets("CartPole-v1")
        >>> -0.02 in sets[2], -0.3 in sets[3]
        (True, True)
    """
    spec = get_task(task)
    if spec.ranges is not None:
        return tuple(_grid(lo, hi, step) for lo, hi, step in spec.ranges)
    low = np.array(spec.obs_low, dtype=float)
    high = np.array(spec.obs_high, dtype=float)
    unbounded = ~(np.isfinite(low) & np.isfinite(high) & (high - low < 1e3))
    if unbounded.any():
        seen_lo, seen_hi = _rollout_range(spec.id, seed=seed, episodes=episodes)
        low = np.where(unbounded, seen_lo, low)
        high = np.where(unbounded, seen_hi, high)
    sets = []
    for lo, hi in zip(low, high):
        step = _nice_step((hi - lo) / (n - 1)) if hi > lo else 1.0
        sets.append(_grid(math.floor(lo / step) * step, math.ceil(hi / step) * step, step))
    return tuple(sets)


def _nice_step(raw: float) -> float:
    exponent = math.floor(math.log10(raw))
    for mantissa in (1.0, 2.0, 2.5, 5.0, 10.0):
        if mantissa * 10.0**exponent >= raw:
            return mantissa * 10.0**exponent
    return 10.0 ** (exponent + 1)  # pragma: no cover


def _grid(lo: float, hi: float, step: float) -> tuple[float, ...]:
    count = int(round((hi - lo) / step)) + 1
    decimals = max(0, -math.floor(math.log10(step)) + 2)
    values = {round(lo + i * step, decimals) + 0.0 for i in range(count)}
    return tuple(sorted(values))


def _rollout_range(task_id: str, *, seed: int, episodes: int) -> tuple[np.ndarray, np.ndarray]:
    import gymnasium as gym

    env = gym.make(task_id)
    env.action_space.seed(seed)
    states = []
    try:
        for i in range(episodes):
            obs, _ = env.reset(seed=seed + i)
            states.append(obs)
            for _ in range(200):
                obs, _, terminated, truncated, _ = env.step(env.action_space.sample())
                states.append(obs)
                if terminated or truncated:
                    break
    finally:
        env.close()
    seen = np.asarray(states, dtype=float)
    return np.percentile(seen, 1, axis=0), np.percentile(seen, 99, axis=0)


def check_policy_fits(policy, task: str | TaskSpec) -> None:
    """Raise :class:`PolicyTaskError` unless every dimension and action of ``policy`` exist.

    Example:
        >>> from basil_gp.policy import Policy, Predicate, Rule
        >>> bad = Policy([Rule((Predicate(7, ">", 0.0),), 1)])
        >>> check_policy_fits(bad, "CartPole-v1")  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        basil_gp.errors.PolicyTaskError: rule 1 uses s[7], but CartPole-v1 has state ...
    """
    for problem in policy_task_problems(policy, task):
        raise PolicyTaskError(problem)


def policy_task_problems(policy, task: str | TaskSpec) -> list[str]:
    """Every way ``policy`` does not fit ``task``, in words (empty when it fits).

    Example:
        >>> from basil_gp.policy import Policy, Predicate, Rule
        >>> bad = Policy([Rule((Predicate(7, ">", 0.0),), 3)])
        >>> for problem in policy_task_problems(bad, "CartPole-v1"):
        ...     print(problem)
        rule 1 uses s[7], but CartPole-v1 has state variables s[0] to s[3]
        rule 1 picks action 3, but CartPole-v1 has actions 0 to 1
    """
    spec = get_task(task)
    problems = []
    for number, rule in enumerate(policy, start=1):
        for pred in rule.predicates:
            if pred.dim >= spec.obs_dim:
                problems.append(
                    f"rule {number} uses s[{pred.dim}], but {spec.id} has state variables "
                    f"s[0] to s[{spec.obs_dim - 1}]"
                )
        if rule.action >= spec.n_actions:
            problems.append(
                f"rule {number} picks action {rule.action}, but {spec.id} has actions "
                f"0 to {spec.n_actions - 1}"
            )
    if policy.fallback >= spec.n_actions:
        problems.append(
            f"the else action {policy.fallback} does not exist: {spec.id} has actions "
            f"0 to {spec.n_actions - 1}"
        )
    return problems
