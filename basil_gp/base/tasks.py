"""What basil-gp knows about a task: spaces, names, limits, threshold sets, profiles.

A task is a Gymnasium id (``"CartPole-v1"``), a module-qualified id whose module
registers the environment on import (``"my_envs:MyCar-v0"``, Gymnasium's convention),
either with ``gymnasium.make`` keyword arguments, or a zero-argument callable that
returns an environment. Its :class:`TaskSpec` is what the env says; its
:class:`TaskProfile` (:data:`PROFILES`, plain data) what is documented of it by hand. A
task of the user's gets a derived profile (:func:`task_profile`). Gymnasium is imported
only when a spec is built.
"""

from __future__ import annotations

import difflib
import functools
import importlib
import keyword
import math
import os
import re
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from decimal import ROUND_HALF_EVEN, Decimal
from typing import Any

import numpy as np

from .checks import check_int
from .errors import PolicyTaskError, TaskError


@dataclass(frozen=True)
class TaskProfile:
    """What basil-gp knows of a task beyond what its env says: one record per task.

    A :class:`TaskSpec` is what the environment itself gives (spaces, bounds, time
    limit, fps) with the names in use; a profile is what is written here by hand for
    a documented task: names, useful ranges, the native kernel, the settings it is
    tuned for, the variables its behaviour is described by and the extra it needs. A
    spec refers to its documented profile by id (:attr:`TaskSpec.profile`). A task of
    the user's has none; :func:`task_profile` derives one for it (the defaults by
    where it runs, the names from the spec), as it completes a documented one.

    Attributes:
        id: the Gymnasium id.
        obs_names, action_names: the documented names, or ``None`` (``s[i]``, integers).
        ranges: per variable ``(low, high, step)`` of its useful range (the threshold
            sets), or ``None`` (from random rollouts).
        max_return: the best possible return where one is known (a run stops there).
        reward_threshold: the "solved" mark of Gymnasium's documentation.
        kernel: the name of the engine's native kernel (``"cartpole"``), or ``None``
            for a task that runs on Gymnasium's own envs.
        defaults: settings of the run schema (:mod:`basil_gp.base.settings`) the task is
            tuned for, above the schema's defaults and those derived from where it runs.
        behaviour_dims: the state variables whose means over an episode place a policy
            in a behavioural archive.
        lowest_step_reward: the lowest reward of a step where it bounds every return
            (``-1``: the lowest return is minus the time limit), else ``None``.
        finite_observations: whether observations are never NaN (the documentation and
            physics give finite numbers).
        extra: the extra of basil-gp the task needs installed (``"box2d"``), or ``None``.

    Example:
        >>> profile = PROFILES["MountainCar-v0"]
        >>> profile.kernel, profile.defaults["episodes"], profile.behaviour_dims
        ('mountain_car', 10, (0, 1))
    """

    id: str
    obs_names: tuple[str, ...] | None = None
    action_names: tuple[str, ...] | None = None
    ranges: tuple[tuple[float, float, float], ...] | None = None
    max_return: float | None = None
    reward_threshold: float | None = None
    kernel: str | None = None
    defaults: Mapping[str, Any] = field(default_factory=dict)
    behaviour_dims: tuple[int, ...] = ()
    lowest_step_reward: float | None = None
    finite_observations: bool = True
    extra: str | None = None


# The documented tasks. Names are Gymnasium's documentation's; ranges are the useful range
# of each variable as (low, high, step) for the threshold sets; the defaults make
# ``basil evolve ENV`` reach the benchmark targets (any of them can be overridden), each
# with its reason beside it; behaviour_dims follow the paper (mean pole angle for
# CartPole, position for MountainCar, the angular trajectory for Acrobot).
PROFILES: dict[str, TaskProfile] = {
    "CartPole-v1": TaskProfile(
        id="CartPole-v1",
        obs_names=("cart_position", "cart_velocity", "pole_angle", "pole_angular_velocity"),
        action_names=("push_left", "push_right"),
        ranges=((-2.4, 2.4, 0.24), (-2.0, 2.0, 0.2), (-0.2, 0.2, 0.02), (-3.0, 3.0, 0.3)),
        max_return=500.0,
        reward_threshold=475.0,
        kernel="cartpole",
        defaults=dict(
            max_rules=2,
            lam=1.0,
            # restart: a search that stalls one failure in 3,000 short of 500 (seed 7:
            # 499.97 after all 500 generations) starts again from random policies after
            # 30 generations without progress; seeds 0-9 then all reach 500 (seed 7 in 49
            # generations), and the others stop at their target before any restart
            # (bench/results/NOTES.md)
            restart=30,
            patience=None,  # a search stops at its target, the best return
        ),
        behaviour_dims=(2, 0),
    ),
    # Gymnasium's older CartPole (200 steps): the native kernel, nothing documented more.
    "CartPole-v0": TaskProfile(
        id="CartPole-v0", reward_threshold=195.0, kernel="cartpole", behaviour_dims=(0, 1)
    ),
    "MountainCar-v0": TaskProfile(
        id="MountainCar-v0",
        obs_names=("position", "velocity"),
        action_names=("accelerate_left", "dont_accelerate", "accelerate_right"),
        ranges=((-1.2, 0.6, 0.05), (-0.07, 0.07, 0.0025)),
        reward_threshold=-110.0,
        kernel="mountain_car",
        defaults=dict(
            max_rules=3,
            lam=0.5,
            episodes=10,
            max_predicates=3,
            confirm=20,
            # restart (with a patience of 120): 1 seed in 10 ended in a basin below -100
            # (seed 2, -103.47); restarting after 60 stalled generations every seed of 0-9
            # ends at -98.96 or -98.67, for about a fifth more time. A restart after 40
            # with a patience of 80 cut searches that would still have climbed (two seeds
            # worse)
            restart=60,
            # twice its restart, so a restarted search has as long to climb as the first
            patience=120,
        ),
        behaviour_dims=(0, 1),
        lowest_step_reward=-1.0,
    ),
    "Acrobot-v1": TaskProfile(
        id="Acrobot-v1",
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
        reward_threshold=-100.0,
        kernel="acrobot",
        defaults=dict(
            max_rules=5,
            lam=0.25,
            confirm=50,
            # horizon: good policies' episodes average about 80 steps, failing children's
            # run to 500; cut at 200, a generation costs about a quarter less (README,
            # Results)
            horizon=200,
            # restart: the search ends in one basin of a seed's drawing, and the final
            # edits lift some basins more than others; restarting after 25 stalled
            # generations (a patience of 75: two restarts) gave seeds 0-19 a median of
            # -78.58 and a worst seed of -81.80, against -78.72 and -88.05 without (14
            # seeds better, 4 worse), in about the same time. A restart after 50 (a
            # patience of 100) changed nothing on seeds 0-3 (bench/results/NOTES.md)
            restart=25,
            patience=75,
            # rounds of advantage-guided edits of the final policy (they stop after 4 in a
            # row accept nothing): up to 16 rather than 8 moved 3 of seeds 0-19 up (seed 8
            # from -79.81 to -77.03), 1 down (seed 2, -78.40 to -78.95), none of the rest
            # (rounds then accepting at 1.5 standard errors, see app.run.FINAL_SIGNIFICANCE)
            improve=16,
            # the final edits from each of the 3 best distinct elites by validation (of
            # the 30 fittest), the best result kept: they lift some starts more than
            # others (bench/results/NOTES.md)
            improve_starts=3,
            # validation: a policy's mean over 1,000 episodes has a standard error of
            # about 0.55, as large as the differences the final choice, its edits and
            # their checks decide on; over 3,000 (0.3), seeds 0-19 gave a median of
            # -75.98 and a worst seed of -78.72, against -76.81 and -79.10 (12 seeds
            # better, 2 worse, 6 the same policy), for up to a fifth more time
            # (bench/results/NOTES.md)
            validation_episodes=3000,
        ),
        behaviour_dims=(4, 5),
        lowest_step_reward=-1.0,
    ),
    "LunarLander-v3": TaskProfile(
        id="LunarLander-v3",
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
        # visits, on steps fine enough for control.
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
        reward_threshold=200.0,
        # Box2D, generic path (~39 k steps/s a core): noisy returns in the hundreds, so
        # more episodes, and room for a heuristic's rules; 200 validation episodes by
        # the rule of derived_defaults. lam: from scratch seeds 0-2 reach 152.95,
        # 159.64 and 139.39, against 116.26, 149.82 and 49.65 with the rule's 0.46 (and
        # -33.21 on seed 0 with the 1.8 of a share of 0.1 %; bench/results/NOTES.md)
        # step_budget: seeds 0-4 were still climbing when 15 M steps (the budget of a
        # task never seen) ran out; with 25 M every seed ends higher (median 146.88,
        # worst 124.06, against 133.43 and 89.16) in 408 to 444 s on two cores
        # (bench/results/NOTES.md)
        defaults=dict(max_rules=12, max_predicates=3, lam=0.5, episodes=20,
                      step_budget=25_000_000),
        behaviour_dims=(0, 3),  # mean x (which side it flies) and vy (how fast it descends)
        extra="box2d",
    ),
}

@dataclass(frozen=True)
class TaskSpec:
    """Everything the language, the engine and the operators need to know of a task.

    Attributes:
        id: the Gymnasium id, e.g. ``"CartPole-v1"`` or ``"my_envs:MyCar-v0"`` (for a
            callable task, its name).
        obs_dim: number of state variables.
        n_actions: number of discrete actions.
        obs_low, obs_high: observation bounds (may be infinite).
        obs_names, action_names: documented names, or ``None`` for ``s[i]`` / integers only.
        reward_threshold: the "solved" mark from the Gymnasium spec, or ``None``.
        max_episode_steps: the time limit, or ``None``.
        max_return: the best possible return where one is known (CartPole-v1: 500;
            ``None`` with keyword arguments or another time limit, which may change it).
        ranges: per variable ``(low, high, step)`` of its useful range, or ``None``.
        env_kwargs: keyword arguments for ``gymnasium.make``, as sorted ``(key, value)``
            pairs.
        factory: for a callable task, the zero-argument callable that makes the env.
        fps: steps per second of simulated time, where the env's metadata says
            (``render_fps``), else ``None``.
        finite_observations: whether observations are never NaN: as the task's profile
            says for a documented task (their documentation and physics give finite
            numbers), and for any ``Box`` with finite bounds;
            ``get_task(..., finite_observations=False)`` opts a task out. With it,
            :func:`~basil_gp.language.verify` and :func:`~basil_gp.simplify` read a
            failed predicate as its complement.

    Example:
        >>> spec = get_task("CartPole-v1")
        >>> spec.obs_dim, spec.n_actions, spec.max_episode_steps
        (4, 2, 500)
        >>> spec.obs_names[2], spec.action_names[1]
        ('pole_angle', 'push_right')
        >>> spec.finite_observations
        True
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
    env_kwargs: tuple[tuple[str, Any], ...] = field(default=(), hash=False)
    factory: Callable[[], Any] | None = field(default=None, hash=False)
    fps: float | None = None
    finite_observations: bool = False

    @property
    def profile(self) -> TaskProfile | None:
        """The documented profile of this task (:data:`PROFILES`, by id), or ``None``
        for a task of the user's (:func:`task_profile` derives one).

        Example:
            >>> get_task("LunarLander-v3").profile.extra
            'box2d'
        """
        return PROFILES.get(self.id)

    @property
    def is_custom(self) -> bool:
        """Whether the env is not exactly a registered id as registered (keyword
        arguments, a callable): such a task never runs on a native kernel."""
        return self.factory is not None or bool(self.env_kwargs)

    def make_kwargs(self, max_episode_steps: int | None = None) -> dict[str, Any]:
        """The keyword arguments ``gymnasium.make`` makes this task's env with (a task
        of a registered id): its ``env_kwargs`` and its time limit, or
        ``max_episode_steps`` in its place.

        Example:
            >>> get_task("CartPole-v1", env_kwargs={"sutton_barto_reward": True}).make_kwargs(10)
            {'sutton_barto_reward': True, 'max_episode_steps': 10}
        """
        kwargs = dict(self.env_kwargs)
        limit = max_episode_steps or self.max_episode_steps  # get_task's limit too
        if limit is not None:
            kwargs["max_episode_steps"] = int(limit)
        return kwargs

    def make_env(self, *, max_episode_steps: int | None = None, render_mode: str | None = None):
        """A new environment of this task (a Gymnasium ``Env``).

        Args:
            max_episode_steps: a time limit replacing the task's own.
            render_mode: passed to ``gymnasium.make`` (a callable task's env must have
                been made with it).

        Example:
            >>> env = get_task("CartPole-v1").make_env(max_episode_steps=10)
            >>> env.spec.max_episode_steps
            10
        """
        import gymnasium as gym

        if self.factory is None:
            kwargs = self.make_kwargs(max_episode_steps)
            if render_mode is None:
                return gym.make(self.id, **kwargs)
            # Gymnasium warns of a render mode its env does not list before it makes the
            # env: where the env then refuses the argument, the error below says it all
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                try:
                    env = gym.make(self.id, render_mode=render_mode, **kwargs)
                except TypeError as exc:
                    if "render_mode" not in str(exc):
                        raise
                    raise TaskError(
                        f"{self.id} cannot be drawn: its env takes no render_mode argument; "
                        f"give its __init__ a render_mode and return {render_mode} frames "
                        "from render()"
                    ) from None
            try:
                for w in caught:  # the env was made: its warnings stand
                    warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
            except Warning:  # a filter turned one into an error: the env goes with it
                env.close()
                raise
            return env
        env = _call_factory(self.factory, self.id)
        if render_mode is not None and getattr(env, "render_mode", None) != render_mode:
            env.close()
            raise TaskError(
                f"{self.id} was made without render_mode={render_mode!r}; make the env "
                f"with it in your callable to draw it"
            )
        limit = max_episode_steps or self.max_episode_steps
        if limit is not None and _time_limit_of(env) != limit:
            env = gym.wrappers.TimeLimit(env, max_episode_steps=int(limit))
        return env

    def time_limit(self) -> int:
        """The steps after which an episode is truncated; a :class:`TaskError` that says
        how to give one when the task has none (an episode might never end).

        Example:
            >>> get_task("CartPole-v1", max_episode_steps=200).time_limit()
            200
        """
        if self.max_episode_steps is None:
            raise TaskError(
                f"{self.id} has no time limit, so an episode may never end; register it "
                "with max_episode_steps=..., wrap it in gymnasium.wrappers.TimeLimit, or "
                "give max_episode_steps to get_task"
            )
        return int(self.max_episode_steps)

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


def get_task(
    task: str | TaskSpec | Callable[[], Any],
    *,
    env_kwargs: Mapping[str, Any] | None = None,
    obs_names: Sequence[str] | None = None,
    action_names: Sequence[str] | None = None,
    max_episode_steps: int | None = None,
    name: str | None = None,
    finite_observations: bool | None = None,
) -> TaskSpec:
    """The :class:`TaskSpec` of a task; a spec passes through (with any overrides).

    Args:
        task: a Gymnasium id, a module-qualified id (``"my_envs:MyCar-v0"``: the module
            is imported first, as ``gymnasium.make`` does), a spec, or a zero-argument
            callable that returns an env.
        env_kwargs: keyword arguments for ``gymnasium.make`` (``{"enable_wind": True}``).
        obs_names: the names a policy may use for the state variables (replacing the
            documented ones).
        action_names: the names a policy may use for the actions (likewise).
        max_episode_steps: the time limit (a callable task's env without one needs it).
        name: a callable task's name in messages and reports.
        finite_observations: whether the observations are never NaN (default: the
            documented tasks, and any ``Box`` with finite bounds).

    Raises:
        TaskError: an unknown id (with close matches), a module that cannot be
            imported, or spaces basil-gp does not support (it needs a flat ``Box``
            observation and a ``Discrete`` action space numbered from 0).

    Example:
        >>> get_task("MountainCar-v0").reward_threshold
        -110.0
        >>> spec = get_task("CartPole-v1", action_names=["left", "right"])
        >>> spec.action_name(1), spec.obs_names[0]
        ('right', 'cart_position')
    """
    if isinstance(task, TaskSpec):
        spec = task
    elif isinstance(task, str):
        kwargs = _check_kwargs(env_kwargs)
        spec = _spec_for(task) if not kwargs else _spec_with_kwargs(task, kwargs)
    elif callable(task):
        spec = _spec_for_factory(task, name, max_episode_steps)
    else:
        raise TaskError(
            "a task is a Gymnasium id such as 'CartPole-v1', 'module:Env-v0' or a "
            f"callable that returns an env, got {task!r}"
        )
    changes: dict[str, Any] = {}
    if env_kwargs and not isinstance(task, str):
        raise TaskError("env_kwargs apply to a Gymnasium id, not to a spec or a callable")
    if obs_names is not None:
        changes["obs_names"] = _check_names(obs_names, spec.obs_dim, "state variable", spec.id)
    if action_names is not None:
        changes["action_names"] = _check_names(action_names, spec.n_actions, "action", spec.id)
    if max_episode_steps is not None and spec.factory is None:
        changes["max_episode_steps"] = _check_limit(max_episode_steps)
        if changes["max_episode_steps"] != spec.max_episode_steps:
            changes["max_return"] = None  # documented for the task's own time limit
    if finite_observations is not None:
        changes["finite_observations"] = bool(finite_observations)
    return replace(spec, **changes) if changes else spec


# A task on Gymnasium's own envs (no native kernel: LunarLander-v3, any task a user
# brings) costs about a hundred times more a generation (LunarLander-v3: 30 policies x
# 20 episodes and a round of policy iteration, 25-50 s on two cores), so it gets a
# smaller run, a held-out test of the best policy alone (a thousand episodes cost a
# minute an elite), one worker process per core and, instead of the genetic algorithm's
# edits tuned for the native tasks, policy iteration on action values every generation,
# branching at 24 points of each episode, spread over it. Policy iteration is what
# climbs there, so the population is small: on LunarLander-v3 a population of 60 spent
# two thirds of each generation on the genetic algorithm and its best policy reached 58
# in 35 generations; with 30, 166 in 18 (bench/RESULTS.md). A run ends on a budget of
# steps rather than of generations: a seed whose episodes crash early gets the
# generations it can afford (LunarLander-v3 from scratch: 30 generations take seed 0
# 20.9 M steps, 592 s on two cores, and seed 4 9 M steps, 235 s). 15 M steps keep a run
# of a task never seen within about ten minutes on two cores (LunarLander-v3 from
# scratch, seeds 0-4: 251 to 273 s with the engine's lander; its profile gives it 25 M;
# bench/results/NOTES.md).
GYMNASIUM_DEFAULTS: dict[str, Any] = dict(
    population=30, step_budget=15_000_000, test_elites=0, iterate_every=1, branch_points=24,
    # no threshold tuning: a round races 20 moves a predicate for about 300 episodes
    # each (LunarLander-v3's 30 predicates: 600 moves, some 180,000 episodes a round)
    tune=0,
    # a branch's value counts to the episode's end: policy iteration's proposals race on
    # real episodes, and whole-episode values rank the rule that really gains higher
    # among them (LunarLander-v3, bench/lunarlander_proposals.py: from a hovering policy
    # the braking rule that lands half the episodes, +99.9, is the surrogate's 7th of
    # 40 with them, its 10th with values counted 60 steps after)
    branch_horizon=0,
    # patience: the step budget alone ran every run to its end, long after its last gain
    # (UnseenCartPole-v1 validated its final score at generation 10 of 64). With 25 the
    # tasks never seen of bench/unseen_envs.py, seeds 0-2, end on the policies the budget
    # alone gives them, UnseenCartPole-v1 in 35 and 40 generations rather than 64 and 63,
    # UnseenMountainCar-v0's seed 0 in 37 rather than 47; with 20 its seed 2 ended 0.94
    # lower. Within its 25 million steps LunarLander-v3 went at most 17 generations
    # without a gain (seeds 0-3 and 7), and seed 4 ends as before (bench/results/NOTES.md)
    patience=25,
)
# A branched action is held this long (simulated seconds) before the policy takes over:
# at 50 steps a second, one step's advantage is too small to learn from.
HOLD_SECONDS = 0.3


PROBE_EPISODES = 20  # random-action episodes of a probe of the task...
PROBE_STEPS = 200  # ...each cut after this many steps
# A predicate costs this share of the task's return scale where its profile documents
# no λ. Too large a share collapses a search to a predicate or two, too small a one only
# lets policies grow: at 0.1 % LunarLander-v3 (its random steps reward far more than a
# good policy's) got 1.8 and from scratch seed 0 ended at -33.21 with 2 predicates; at
# this share it gets 0.46 and seeds 0-2 reach 49.65 to 149.82, and the paper's tasks run
# as tasks never seen score the same at both (bench/results/NOTES.md). The documented
# tasks' λ are 1.1 to 10 times what it gives them (CartPole-v1 1.0 against 0.12,
# MountainCar-v0 0.5 against 0.05, Acrobot-v1 0.25 against 0.12, LunarLander-v3 0.5
# against 0.46)
LAM_SHARE = 0.00025
# On Gymnasium's envs a validation runs at most this many steps (episodes at their time
# limit), within VALIDATION_RANGE episodes: LunarLander-v3 (1,000 steps) gets 200, about
# ten seconds on two cores, where each generation validates up to four elites
VALIDATION_STEPS = 200_000
VALIDATION_RANGE = (200, 1000)


def derived_defaults(spec: TaskSpec, *, native: bool,
                     documented: Sequence[str] = ()) -> dict[str, Any]:
    """The defaults a task gets by one rule from what can be measured of it, beneath
    those its profile documents (``documented``, the keys the rule leaves alone):

    - ``lam``: :data:`LAM_SHARE` of the task's :func:`return_scale` (:func:`derived_lam`);
    - on a native kernel, nothing else (the schema's defaults are those);
    - on Gymnasium's envs, :data:`GYMNASIUM_DEFAULTS`, every core as workers, each
      branched action held ``HOLD_SECONDS`` of simulated time (the env's
      ``render_fps``; one step where it has none), and ``VALIDATION_STEPS`` over the
      time limit as validation episodes, within ``VALIDATION_RANGE``.

    Example:
        >>> derived_defaults(get_task("CartPole-v1"), native=True)
        {'lam': 0.12}
        >>> d = derived_defaults(get_task("CartPole-v1"), native=False, documented=["lam"])
        >>> d["population"], d["iterate_every"], d["branch_hold"], d["validation_episodes"]
        (30, 1, 15, 400)
    """
    derived: dict[str, Any] = {}
    if "lam" not in documented:
        derived["lam"] = derived_lam(spec)
    if native:
        return derived
    hold = max(1, round(HOLD_SECONDS * spec.fps)) if spec.fps else 1
    derived.update(GYMNASIUM_DEFAULTS, workers=os.cpu_count() or 1, branch_hold=hold)
    if "validation_episodes" not in documented:
        low, high = VALIDATION_RANGE
        per_episode = spec.max_episode_steps or PROBE_STEPS
        derived["validation_episodes"] = min(high, max(low, VALIDATION_STEPS // per_episode))
    return derived


def task_profile(task: str | TaskSpec | Callable[[], Any], *, native: bool) -> TaskProfile:
    """The profile a run on ``task`` uses: the documented one (by id) or, for a task of
    the user's, one derived from its spec (its names, no ranges: threshold sets from
    rollouts, the first two variables as behaviour), with the defaults derived from
    where it runs (:func:`derived_defaults`) beneath the documented ones.

    Args:
        task: a task, as :func:`get_task` takes it.
        native: whether the task runs on a native kernel (the engine says:
            :func:`basil_gp.engine.rollouts.task_kernel`).

    Example:
        >>> task_profile("CartPole-v1", native=True).defaults["max_rules"]
        2
        >>> spec = get_task("CartPole-v1", env_kwargs={"sutton_barto_reward": True})
        >>> profile = task_profile(spec, native=False)
        >>> profile.kernel, profile.defaults["max_rules"], profile.defaults["iterate_every"]
        (None, 2, 1)
    """
    spec = get_task(task)
    documented = spec.profile
    profile = documented or TaskProfile(
        id=spec.id,
        reward_threshold=spec.reward_threshold,
        behaviour_dims=tuple(range(min(2, spec.obs_dim))),
        finite_observations=spec.finite_observations,
    )
    own = dict(profile.defaults)
    if "lam" in own:
        own["lam"] = documented_lam(spec, own["lam"])
    return replace(
        profile,
        obs_names=spec.obs_names,
        action_names=spec.action_names,
        max_return=spec.max_return,  # the documented one, unless the env was changed
        kernel=profile.kernel if native else None,
        defaults={**derived_defaults(spec, native=native, documented=list(own)), **own},
    )


@functools.cache
def _spec_for(task_id: str) -> TaskSpec:
    return _build_spec(task_id, ())


_WITH_KWARGS: dict[str, TaskSpec] = {}


def _spec_with_kwargs(task_id: str, env_kwargs: tuple[tuple[str, Any], ...]) -> TaskSpec:
    key = repr((task_id, env_kwargs))  # values may be unhashable (lists, tables)
    if key not in _WITH_KWARGS:
        _WITH_KWARGS[key] = _build_spec(task_id, env_kwargs)
    return _WITH_KWARGS[key]


def _build_spec(task_id: str, env_kwargs: tuple[tuple[str, Any], ...]) -> TaskSpec:
    import gymnasium as gym

    gym_spec = registered_spec(task_id)
    kwargs = dict(env_kwargs)
    try:
        env = gym.make(task_id, **kwargs)
    except (ImportError, gym.error.DependencyNotInstalled) as exc:
        # Gymnasium's DependencyNotInstalled is not an ImportError
        raise TaskError(_missing_extra_message(task_id, exc)) from None
    except TypeError as exc:
        raise TaskError(f"cannot create {task_id!r} with {kwargs}: {exc}") from None
    except Exception as exc:  # pragma: no cover - environment constructors vary
        raise TaskError(f"cannot create {task_id!r}: {exc}") from None
    try:
        limit = kwargs.get("max_episode_steps", gym_spec.max_episode_steps)
        return _spec_of_env(env, task_id, gym_spec.reward_threshold, limit, env_kwargs)
    finally:
        env.close()


def _spec_for_factory(factory: Callable[[], Any], name: str | None, limit: int | None) -> TaskSpec:
    task_id = name or getattr(factory, "__name__", None) or type(factory).__name__
    if task_id == "<lambda>":
        task_id = "custom-env"
    env = _call_factory(factory, task_id)
    try:
        env_spec = getattr(env, "spec", None)
        threshold = getattr(env_spec, "reward_threshold", None)
        limit = _check_limit(limit) if limit is not None else _time_limit_of(env)
        spec = _spec_of_env(env, task_id, threshold, limit, ())
    finally:
        env.close()
    return replace(spec, factory=factory)


def _call_factory(factory: Callable[[], Any], task_id: str):
    try:
        env = factory()
    except Exception as exc:
        raise TaskError(f"the callable for task {task_id!r} failed: {exc}") from None
    if not (hasattr(env, "reset") and hasattr(env, "step") and hasattr(env, "action_space")):
        raise TaskError(
            f"the callable for task {task_id!r} returned {type(env).__name__}, not a "
            "Gymnasium env (it needs reset, step, observation_space and action_space)"
        )
    return env


def _spec_of_env(env, task_id, reward_threshold, limit, env_kwargs) -> TaskSpec:
    import gymnasium as gym

    obs_space, act_space = env.observation_space, env.action_space
    supported = (
        "basil-gp supports a flat (1-D) Box observation space and a Discrete action "
        "space numbered from 0"
    )
    if not isinstance(act_space, gym.spaces.Discrete):
        raise TaskError(
            f"{task_id} has a {act_space} action space; {supported} (a "
            "gymnasium.ActionWrapper can map a few numbered actions onto its values)."
        )
    if not isinstance(obs_space, gym.spaces.Box) or len(obs_space.shape) != 1:
        raise TaskError(
            f"{task_id} has a {obs_space} observation space; {supported} "
            "(gymnasium.wrappers.FlattenObservation makes one of it)."
        )
    if int(act_space.start) != 0:
        raise TaskError(
            f"{task_id} numbers its actions from {act_space.start}; {supported} "
            "(wrap it in a gymnasium.ActionWrapper that adds the offset)."
        )
    profile = PROFILES.get(task_id)
    fps = getattr(env, "metadata", {}).get("render_fps")
    bounded = bool(np.all(np.isfinite(obs_space.low)) and np.all(np.isfinite(obs_space.high)))
    return TaskSpec(
        id=task_id,
        obs_dim=int(obs_space.shape[0]),
        n_actions=int(act_space.n),
        obs_low=tuple(float(x) for x in obs_space.low),
        obs_high=tuple(float(x) for x in obs_space.high),
        obs_names=profile.obs_names if profile else None,
        action_names=profile.action_names if profile else None,
        reward_threshold=reward_threshold,
        max_episode_steps=None if limit is None else int(limit),
        # documented of the env as registered: keyword arguments may change it
        # (CartPole-v1's max_episode_steps, its sutton_barto_reward)
        max_return=profile.max_return if profile and not env_kwargs else None,
        ranges=profile.ranges if profile else None,
        env_kwargs=env_kwargs,
        fps=float(fps) if isinstance(fps, (int, float)) and fps > 0 else None,
        finite_observations=profile.finite_observations if profile else bounded,
    )


def registered_spec(task_id: str):
    """Gymnasium's ``EnvSpec`` of ``task_id``, importing the module of a
    ``"module:Env-vN"`` id first (the module registers the env on import).

    Example:
        >>> registered_spec("CartPole-v1").max_episode_steps
        500
    """
    import gymnasium as gym

    module, _, env_name = task_id.rpartition(":")
    if module:
        before = set(gym.registry)
        try:
            importlib.import_module(module)
        except ImportError as exc:
            raise TaskError(
                f"cannot import module {module!r} of task {task_id!r}: {exc}; the module "
                "must be importable from the current directory or the Python path, and "
                "register the env on import (gymnasium.register(...))"
            ) from None
        except Exception as exc:
            raise TaskError(
                f"importing module {module!r} of task {task_id!r} failed: {exc}"
            ) from None
        _REGISTERED_BY.setdefault(module, set()).update(set(gym.registry) - before)
    try:
        return gym.spec(env_name)
    except Exception:
        raise TaskError(_unknown_id_message(task_id, module, env_name)) from None


# The ids each module-qualified task's module registered when it was imported.
_REGISTERED_BY: dict[str, set[str]] = {}


def _unknown_id_message(task_id: str, module: str, env_name: str) -> str:
    """Why ``task_id`` is unknown, with close matches: for a module-qualified id, among
    the ids its module registers."""
    import gymnasium as gym

    if not module:
        close = difflib.get_close_matches(env_name, list(gym.registry), n=3, cutoff=0.5)
        hint = f" Did you mean {', '.join(map(repr, close))}?" if close else ""
        return (
            f"unknown task id {task_id!r}.{hint} (An env of your own: give the module "
            f"that registers it, as in 'my_envs:{env_name or 'MyEnv-v0'}'.)"
        )
    own = {i for i, s in gym.registry.items() if _entry_module(s.entry_point) == module}
    own = sorted(own | _REGISTERED_BY.get(module, set()))  # type: ignore[assignment]
    if not own:
        return (
            f"unknown task id {task_id!r}: module {module!r} was imported, but "
            f"{env_name!r} is not registered (the module should call "
            f"gymnasium.register({env_name!r}, entry_point=..., max_episode_steps=...) "
            "on import)"
        )
    close = difflib.get_close_matches(env_name, own, n=3, cutoff=0.5)
    if close:
        hint = f"; did you mean {', '.join(repr(f'{module}:{c}') for c in close)}?"
    else:
        hint = f"; it registers {', '.join(repr(f'{module}:{c}') for c in own[:10])}"  # type: ignore[index]
    return f"unknown task id {task_id!r}: module {module!r} does not register {env_name!r}{hint}"


def _entry_module(entry_point) -> str | None:
    """The module an ``EnvSpec.entry_point`` (``"pkg.mod:Class"`` or a callable) is in."""
    if isinstance(entry_point, str):
        return entry_point.partition(":")[0]
    return getattr(entry_point, "__module__", None)


def _time_limit_of(env) -> int | None:
    """The time limit an env enforces: its spec's, else a ``TimeLimit`` wrapper's."""
    limit = getattr(getattr(env, "spec", None), "max_episode_steps", None)
    while limit is None and env is not None:
        limit = getattr(env, "_max_episode_steps", None)
        env = getattr(env, "env", None)
    return None if limit is None else int(limit)


def _check_limit(limit) -> int:
    return check_int(limit, "max_episode_steps", error=TaskError)


def _check_kwargs(env_kwargs: Mapping[str, Any] | None) -> tuple[tuple[str, Any], ...]:
    if env_kwargs is None:
        return ()
    if not isinstance(env_kwargs, Mapping) or not all(isinstance(k, str) for k in env_kwargs):
        raise TaskError(
            f"env_kwargs must map argument names to values, such as "
            f'{{"enable_wind": true}}, got {env_kwargs!r}'
        )
    return tuple(sorted(env_kwargs.items()))


_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
_RESERVED = {"if", "elif", "else", "then", "and", "s"}


def _check_names(names: Sequence[str], count: int, kind: str, task_id: str) -> tuple[str, ...]:
    """``names`` as a tuple, if they can name ``count`` things in a policy."""
    if isinstance(names, str):
        names = [n.strip() for n in names.split(",")]
    names = tuple(names)
    if len(names) != count:
        raise TaskError(
            f"{task_id} has {count} {kind}s, but {len(names)} names were given: "
            f"{', '.join(map(str, names))}"
        )
    for n in names:
        if not isinstance(n, str) or not _NAME.match(n) or n in _RESERVED or keyword.iskeyword(n):
            raise TaskError(
                f"{n!r} cannot name a {kind}: a name is letters, digits and '_', starts "
                f"with a letter or '_', and is not one of {', '.join(sorted(_RESERVED))}"
            )
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise TaskError(f"{kind} names must differ; {', '.join(dup)} appears twice")
    return names


def _missing_extra_message(task_id: str, exc: Exception) -> str:
    """What to install: the extra of the task's profile, else Box2D where the error
    names it (any of Gymnasium's Box2D envs)."""
    profile = PROFILES.get(task_id)
    extra = profile.extra if profile is not None else None
    if extra == "box2d" or (extra is None and "box2d" in str(exc).lower()):
        return (
            f"{task_id} needs Box2D, which is not installed; install the box2d extra: "
            'pip install "basil-gp[box2d]" (that is, gymnasium[box2d])'
        )
    if extra is not None:
        return (
            f"{task_id} needs a package that is not installed ({exc}); install its extra: "
            f'pip install "basil-gp[{extra}]"'
        )
    return f"{task_id} needs a package that is not installed: {exc}"


def threshold_sets(
    task: str | TaskSpec, n: int = 21, *, seed: int = 0, episodes: int = PROBE_EPISODES
) -> tuple[tuple[float, ...], ...]:
    """Per state variable, the sorted values a predicate threshold may take.

    Known tasks use their documented useful ranges; any other task the range of the
    states short random rollouts visit (1st to 99th percentile, within the observation
    bounds), as the first generation's policies do, or the bounds where a variable does
    not move in them and they are finite and sensible. Values are evenly spaced on a
    round step.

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
    bounded = np.isfinite(low) & np.isfinite(high) & (high - low < 1e3)
    probe = probe_task(spec, seed=seed, episodes=episodes)
    seen_lo, seen_hi = probe.low, probe.high
    moves = seen_hi > seen_lo
    low = np.where(moves, np.maximum(seen_lo, low), np.where(bounded, low, seen_lo))
    high = np.where(moves, np.minimum(seen_hi, high), np.where(bounded, high, seen_hi))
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


@dataclass(frozen=True)
class TaskProbe:
    """What short random-action rollouts of a task show (:func:`probe_task`).

    Attributes:
        low, high: per state variable, the 1st and 99th percentiles of the states seen.
        step_reward: the median |reward| of a step.
        largest_return: the largest |return| of an episode (cut at ``PROBE_STEPS``).
    """

    low: np.ndarray
    high: np.ndarray
    step_reward: float
    largest_return: float


_PROBES: dict[str, TaskProbe] = {}


def probe_task(task: str | TaskSpec, *, seed: int = 0,
               episodes: int = PROBE_EPISODES) -> TaskProbe:
    """Random-action rollouts of ``task`` (reset seeds ``seed + i``, the action space
    seeded with ``seed``), the states and rewards an untrained search starts among;
    measured once per task and process.

    Example:
        >>> probe = probe_task("CartPole-v1")
        >>> probe.step_reward, bool(probe.low[2] < 0 < probe.high[2])
        (1.0, True)
    """
    spec = get_task(task)
    key = repr((spec, seed, episodes))
    if key not in _PROBES:
        env = spec.make_env()
        env.action_space.seed(seed)
        states, rewards, returns = [], [], []
        try:
            for i in range(episodes):
                obs, _ = env.reset(seed=seed + i)
                states.append(obs)
                total = 0.0
                for _ in range(PROBE_STEPS):
                    obs, reward, terminated, truncated, _ = env.step(env.action_space.sample())
                    states.append(obs)
                    rewards.append(abs(float(reward)))
                    total += float(reward)
                    if terminated or truncated:
                        break
                returns.append(abs(total))
        finally:
            env.close()
        seen = np.asarray(states, dtype=float)
        _PROBES[key] = TaskProbe(
            low=np.percentile(seen, 1, axis=0),
            high=np.percentile(seen, 99, axis=0),
            step_reward=float(np.median(rewards)) if rewards else 0.0,
            largest_return=max(returns, default=0.0),
        )
    return _PROBES[key]


def return_scale(task: str | TaskSpec) -> float:
    """How large the task's returns are: its time limit times the median |reward| of a
    step of :func:`probe_task`; where most steps reward nothing (a sparse reward), the
    largest |return| of the probe's episodes; 0 where no step rewarded anything.

    Example:
        >>> return_scale("CartPole-v1")  # 500 steps of reward 1
        500.0
        >>> return_scale(get_task("CartPole-v1", env_kwargs={"sutton_barto_reward": True}))
        1.0
    """
    spec = get_task(task)
    probe = probe_task(spec)
    if probe.step_reward > 0:
        return (spec.max_episode_steps or PROBE_STEPS) * probe.step_reward
    return probe.largest_return


def derived_lam(task: str | TaskSpec) -> float:
    """λ for a task that documents none: :data:`LAM_SHARE` of its :func:`return_scale`
    (two significant digits, :func:`two_digits`), so that a predicate costs the same
    share of the return whatever the rewards' units.

    Example:
        >>> derived_lam("CartPole-v1"), derived_lam("MountainCar-v0")
        (0.12, 0.05)
    """
    return two_digits(LAM_SHARE * return_scale(task))


def two_digits(x: float) -> float:
    """``x`` to two significant digits, a half to the even digit in decimal, so that a λ
    scales exactly with the rewards' units (binary floats round 0.125 down and 0.00125 up).

    Example:
        >>> two_digits(0.125), two_digits(0.00125), two_digits(12.5), two_digits(0.461576)
        (0.12, 0.0012, 12.0, 0.46)
    """
    if x == 0 or not math.isfinite(x):
        return float(x)
    exact = Decimal(f"{x:.12g}")  # without the binary product's last-digit noise
    step = Decimal(1).scaleb(exact.adjusted() - 1)
    return float(exact.quantize(step, rounding=ROUND_HALF_EVEN))


# A documented λ is measured on the env as registered. Where keyword arguments or a time
# limit change the task's return scale by more than this factor either way (CartPole-v1's
# sutton_barto_reward: from 500 to 1), it is scaled with the return scale; within it
# (LunarLander-v3's wind: from 1,846 to 2,136) it stays as documented.
RESCALE_FACTOR = 2.0


def documented_lam(spec: TaskSpec, lam: float) -> float:
    """The documented ``lam`` of ``spec``'s profile, for ``spec``. If the env is the one
    registered, or its return scale (:func:`return_scale`) is within
    :data:`RESCALE_FACTOR` of the registered env's, this is ``lam``. Otherwise it is
    ``lam`` times the ratio of the two scales, to two significant digits, so that a
    predicate costs the same share of the return.

    Example:
        >>> documented_lam(get_task("CartPole-v1"), 1.0)
        1.0
        >>> documented_lam(get_task("CartPole-v1", env_kwargs={"sutton_barto_reward": True}), 1.0)
        0.002
    """
    registered = get_task(spec.id)
    if not spec.is_custom and spec.max_episode_steps == registered.max_episode_steps:
        return lam
    base = return_scale(registered)
    ratio = return_scale(spec) / base if base > 0 else 1.0
    if 1 / RESCALE_FACTOR <= ratio <= RESCALE_FACTOR:
        return lam
    return two_digits(lam * ratio)


def check_policy_fits(policy, task: str | TaskSpec) -> None:
    """Raise :class:`PolicyTaskError` unless every dimension and action of ``policy`` exist.

    Example:
        >>> from basil_gp.language.policy import Policy, Predicate, Rule
        >>> bad = Policy([Rule((Predicate(7, ">", 0.0),), 1)])
        >>> check_policy_fits(bad, "CartPole-v1")  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        basil_gp.PolicyTaskError: rule 1 uses s[7], but CartPole-v1 has state ...
    """
    for problem in policy_task_problems(policy, task):
        raise PolicyTaskError(problem)


def policy_task_problems(policy, task: str | TaskSpec) -> list[str]:
    """Every way ``policy`` does not fit ``task``, in words (empty when it fits).

    Example:
        >>> from basil_gp.language.policy import Policy, Predicate, Rule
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
