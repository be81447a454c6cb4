"""``evaluate``: every policy on the same episodes, in one batched rollout."""

from __future__ import annotations

import operator
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal, overload

import numpy as np

from ..base.checks import check_int
from ..base.errors import BasilError, PolicyTaskError
from ..base.settings import SETTINGS
from ..base.tasks import TaskSpec, check_policy_fits, get_task
from ..language.policy import Policy
from .arrays import compile_policies
from .generic import rollout_generic
from .numpy_kernels import native_kernel, rollout_native

DEFAULT_EPISODES = 100
NATIVE_BATCH = 8192  # environments stepped together by a native kernel
GENERIC_BATCH = 32  # environment copies stepped together on the generic path
BACKENDS = SETTINGS["backend"].choices  # ("auto", "numba", "numpy", "gymnasium")


@dataclass(frozen=True)
class Evaluation:
    """What ``evaluate(..., details=True)`` returns.

    Attributes:
        returns: ``[P, E]`` undiscounted returns (float64).
        lengths: ``[P, E]`` steps of each episode.
        state_mean, state_min, state_max: ``[P, E, D]`` statistics of the observations
            each policy acted on in each episode (float64).
        rule_counts: ``[P, R + 1]`` steps each rule fired, summed over episodes; the last
            column counts the fallback, columns past a policy's rule count are 0.

    Example:
        >>> from basil_gp import evaluate, parse
        >>> e = evaluate(parse("if s[2] > 0 then 1 else 0"), "CartPole-v1", seeds=[0, 1],
        ...              details=True)
        >>> e.returns, e.lengths, e.rule_counts
        (array([[41., 51.]]), array([[41, 51]]), array([[47, 45]]))
        >>> e.state_mean.shape
        (1, 2, 4)
    """

    returns: np.ndarray
    lengths: np.ndarray
    state_mean: np.ndarray
    state_min: np.ndarray
    state_max: np.ndarray
    rule_counts: np.ndarray


@overload
def evaluate(
    policies: Sequence[Policy] | Policy,
    task: str | TaskSpec,
    episodes: int | None = None,
    seed: int = 0,
    *,
    seeds: Sequence[int] | None = None,
    max_batch: int | None = None,
    details: Literal[False] = ...,
    backend: str = "auto",
    max_steps: int | None = None,
    references: Sequence[int] | None = None,
) -> np.ndarray: ...


@overload
def evaluate(
    policies: Sequence[Policy] | Policy,
    task: str | TaskSpec,
    episodes: int | None = None,
    seed: int = 0,
    *,
    seeds: Sequence[int] | None = None,
    max_batch: int | None = None,
    details: Literal[True],
    backend: str = "auto",
    max_steps: int | None = None,
    references: Sequence[int] | None = None,
) -> Evaluation: ...


@overload
def evaluate(
    policies: Sequence[Policy] | Policy,
    task: str | TaskSpec,
    episodes: int | None = None,
    seed: int = 0,
    *,
    seeds: Sequence[int] | None = None,
    max_batch: int | None = None,
    details: bool = ...,
    backend: str = "auto",
    max_steps: int | None = None,
    references: Sequence[int] | None = None,
) -> np.ndarray | Evaluation: ...


def evaluate(
    policies: Sequence[Policy] | Policy,
    task: str | TaskSpec,
    episodes: int | None = None,
    seed: int = 0,
    *,
    seeds: Sequence[int] | None = None,
    max_batch: int | None = None,
    details: bool = False,
    backend: str = "auto",
    max_steps: int | None = None,
    references: Sequence[int] | None = None,
) -> np.ndarray | Evaluation:
    """Undiscounted returns ``[P, E]`` of every policy on the same ``E`` episodes.

    Episode ``i`` starts from Gymnasium's ``reset(seed=seed + i)`` (or ``seeds[i]``), and
    every return equals, exactly, the one a plain ``gymnasium.make`` + ``step`` loop with
    :meth:`Policy.act <basil_gp.Policy.act>` gets. CartPole-v1, MountainCar-v0 and
    Acrobot-v1 run on native kernels, compiled with Numba where it is installed and exact
    on the machine (:mod:`basil_gp.engine.numba_kernels`), as NumPy array code otherwise; any
    other registered task with a flat Box observation and Discrete actions runs through
    Gymnasium's vector API.

    Args:
        policies: a sequence of policies (or a single one).
        task: a Gymnasium id or a :class:`~basil_gp.TaskSpec`.
        episodes: episodes per policy; default ``len(seeds)`` if given, else 100.
        seed: the seed of episode 0.
        seeds: explicit reset seeds, one per episode (replaces ``seed``).
        max_batch: most environments stepped at once (the work is split to fit) by the
            NumPy kernels and the generic path; the compiled kernels keep one at a time.
        details: return an :class:`Evaluation` with lengths, observation statistics
            and rule counts instead of the returns alone.
        backend: how the native kernels run: ``"auto"`` (compiled where possible),
            ``"numba"`` (compiled, or an error), ``"numpy"``, or ``"gymnasium"`` (no
            kernel: Gymnasium's own environments, as for any other task); the returns
            are the same.
        max_steps: the episodes' time limit (default: the task's own): an episode still
            running then is truncated, as by Gymnasium's ``TimeLimit`` wrapper
            (``gymnasium.make(id, max_episode_steps=max_steps)``).
        references: for each policy, the index of an earlier one it may act like (its
            parent, say; ``-1``: none). On the compiled kernels a policy follows its
            reference's path through each episode without stepping the physics while
            it picks the same actions, and steps on from where it picks another; on
            Gymnasium's envs an episode where it picks the reference's action at every
            state is not run again. The results are the same, found in fewer steps
            where policies are alike (the tasks are deterministic once reset).

    Raises:
        TaskError: an unknown id or unsupported spaces.
        PolicyTaskError: a policy reads a variable or picks an action the task lacks.

    Example:
        >>> from basil_gp.language.policy import Policy, Predicate, Rule
        >>> p = Policy([Rule((Predicate(2, ">", -0.02), Predicate(3, ">", -0.3)), 1)], 0)
        >>> evaluate(p, "CartPole-v1", episodes=3, seed=0)
        array([[428., 500., 500.]])
        >>> evaluate([p], "CartPole-v1", seeds=[7], details=True).lengths
        array([[500]])
        >>> evaluate(p, "CartPole-v1", episodes=3, seed=0, max_steps=450)
        array([[428., 450., 450.]])
    """
    if isinstance(policies, Policy):
        policies = [policies]
    policies = list(policies)
    for i, policy in enumerate(policies):
        if not isinstance(policy, Policy):
            raise TypeError(f"policies must be Policy objects; item {i} is {type(policy).__name__}")
    spec = get_task(task)
    for i, policy in enumerate(policies):
        try:
            check_policy_fits(policy, spec)
        except PolicyTaskError as exc:
            where = f"policy {i}: " if len(policies) > 1 else ""
            raise PolicyTaskError(f"{where}{exc}") from None
    seeds = _resolve_seeds(episodes, seed, seeds)
    limit = _time_limit(spec)  # also checks that the id is registered
    max_steps = limit if max_steps is None else check_int(max_steps, "max_steps")
    if max_batch is not None:
        check_int(max_batch, "max_batch")
    if references is not None and len(references) != len(policies):
        raise ValueError(f"references must have one entry per policy ({len(policies)}), "
                         f"got {len(references)}")
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    compiled = compile_policies(policies)
    kernel = task_kernel(spec) if backend != "gymnasium" else None
    if kernel is not None:
        if backend != "numpy" and _compiled_ready(backend):
            from .numba_kernels import rollout_jit

            run = rollout_jit(kernel, compiled, spec.id, seeds, max_steps, details=details,
                              references=references)
        else:
            run = rollout_native(
                kernel, compiled, spec.id, seeds, max_steps,
                capacity=max_batch or NATIVE_BATCH, details=details,
            )
    else:
        run = rollout_generic(
            compiled, spec, seeds, max_steps, n_envs=max_batch or GENERIC_BATCH,
            details=details, references=references,
        )
    if not details:
        return run.returns
    return Evaluation(
        returns=run.returns,
        lengths=run.lengths,
        state_mean=run.state_sum / np.maximum(run.lengths, 1)[..., None],
        state_min=run.state_min.astype(np.float64),
        state_max=run.state_max.astype(np.float64),
        rule_counts=run.rule_counts,
    )


@dataclass(frozen=True)
class BranchValues:
    """What :func:`branch_values` returns: the states one policy visits, and the return
    its episode would have had with each action taken there.

    Attributes:
        obs: ``[N, D]`` the observation at each branch point (as Gymnasium returns it).
        returns: ``[N, A]`` the episode's whole return had the policy taken action ``a``
            at that point (held ``hold`` steps) and followed its rules after; the
            policy's own action scores the policy followed, the episode's actual return
            (``follow`` where the branches stop early).
        episode: ``[N]`` which episode (index into the seeds) each point is from.
        step: ``[N]`` the step of the episode each point is at.
        episodes: how many episodes were run.
        stride: the steps between branch points.
        weight: ``[N]`` how many of its episode's steps each point stands for
            (``stride``, or more where a long episode's points were sampled).
        exact: whether every value is exact (the env replayed deterministically); else
            they are one-sample estimates.
        hold: the steps each branch held its action before following the policy.
        follow: ``[N]`` the return had the policy simply followed its rules at each
            point, counted to where the branches stop: ``returns`` at the policy's own
            action (``None`` from the compiled kernels: the same). Holding the policy's
            own action would not be what the policy does where it pulses an action.
    """

    obs: np.ndarray
    returns: np.ndarray
    episode: np.ndarray
    step: np.ndarray
    episodes: int
    stride: int = 1
    weight: np.ndarray | None = None
    exact: bool = True
    hold: int = 1
    follow: np.ndarray | None = None

    def weights(self) -> np.ndarray:
        """``[N]`` the steps each point stands for (``weight``, else ``stride``)."""
        if self.weight is not None:
            return np.asarray(self.weight, dtype=np.float64)
        return np.full(len(self.obs), float(self.stride))


def branch_values(
    policy: Policy,
    task: str | TaskSpec,
    seeds: Sequence[int],
    *,
    stride: int = 1,
    max_points: int | None = None,
    hold: int = 1,
    horizon: int | None = None,
    backend: str = "auto",
    map=map,
) -> BranchValues:
    """Run ``policy`` on each seed's episode; every ``stride``-th step, branch: take each
    action there and follow the policy to the end.

    A Gymnasium env reset with a seed is deterministic (the random draws of its
    ``step`` included), so each branch's return is exact: ``returns[n, a] -
    returns[n, policy's action]`` is the advantage of ``a`` at state ``n``.
    CartPole-v1, MountainCar-v0 and Acrobot-v1 branch in their compiled kernels
    (Numba, giving NumPy's sin, cos and pow bits on this machine); any other task, or
    ``backend="gymnasium"``, replays each episode's action prefix from its seed in
    Gymnasium's own envs and branches there (:mod:`basil_gp.engine.branching`), which
    also checks that the replay is deterministic (else ``exact`` is ``False`` and a
    :class:`~basil_gp.engine.branching.NotDeterministicWarning` says so).

    Args:
        policy: the policy.
        task: the task.
        seeds: one episode per reset seed.
        stride: branch at every ``stride``-th step.
        max_points: at most this many branch points per episode, spread over it (the
            Gymnasium path; long episodes cost the square of their length otherwise).
        hold: steps a branch holds its action before the policy takes over (the
            Gymnasium path; 1: a one-step deviation).
        horizon: a branch ends this many steps after its held action, its value the
            episode's return up to there (the Gymnasium path; ``None``: the whole
            episode).
        backend: ``"auto"``, or ``"gymnasium"`` to branch in Gymnasium's envs.
        map: a ``map``-like callable for the Gymnasium path's chunks of episodes.

    Example:
        >>> from basil_gp import parse
        >>> p = parse("if s[2] > 0 then 1 else 0")
        >>> b = branch_values(p, "CartPole-v1", [0])
        >>> own = b.returns[np.arange(len(b.obs)), [p.act(o) for o in b.obs]]
        >>> b.returns.shape, set(own.tolist())  # 41 steps, each the episode's 41 on its own
        ((41, 2), {41.0})
        >>> b.returns[0].tolist()  # pushing right at the start would have lasted 47
        [41.0, 47.0]
        >>> g = branch_values(p, "CartPole-v1", [0], backend="gymnasium")
        >>> bool((g.returns == b.returns).all()), g.exact
        (True, True)
    """
    spec = get_task(task)
    check_policy_fits(policy, spec)
    check_int(stride, "stride")
    check_int(hold, "hold")
    if max_points is not None:
        check_int(max_points, "max_points")
    if horizon is not None:
        check_int(horizon, "horizon")
    if backend not in ("auto", "gymnasium"):
        raise ValueError(f"backend must be 'auto' or 'gymnasium', got {backend!r}")
    seeds = [operator.index(s) for s in seeds]
    kernel = task_kernel(spec) if backend == "auto" else None
    native = hold == 1 and max_points is None and horizon is None
    if kernel is not None and native and _compiled_ready("auto"):
        from .numba_kernels import branch_values_jit

        obs, returns, episode, step = branch_values_jit(
            kernel, compile_policies([policy]), spec.id, seeds, _time_limit(spec), stride
        )
        return BranchValues(obs, returns, episode, step, len(seeds), stride)
    from .branching import branch_generic

    obs, returns, episode, step, weight, exact, follow = branch_generic(
        policy, spec, seeds, max_steps=_time_limit(spec), stride=stride,
        max_points=max_points, hold=hold, horizon=horizon, map=map,
    )
    return BranchValues(obs, returns, episode, step, len(seeds), stride, weight, exact, hold,
                        follow)


def warm_up(task: str | TaskSpec) -> None:
    """Load the compiled kernels ``task`` runs on (compiling them after an install), so
    that the first timed evaluation does not pay for them: the rollout kernel (one
    short episode) and the branching kernel of the edits (one episode branched at its
    first step); nothing if the task has no native kernel.

    Example:
        >>> warm_up("CartPole-v1")
    """
    spec = get_task(task)
    if task_kernel(spec) is not None:
        evaluate([Policy([], 0)], spec, episodes=1)
        if _compiled_ready("auto"):
            from .numba_kernels import branch_values_jit

            # a stride of the whole time limit: one branch point, a few episodes' steps
            branch_values_jit(task_kernel(spec), compile_policies([Policy([], 0)]), spec.id,
                              [0], _time_limit(spec), _time_limit(spec))


def _compiled_ready(backend: str) -> bool:
    from .numba_kernels import jit_ready  # imports Numba: only once a native task is evaluated

    if jit_ready():
        return True
    if backend == "numba":
        raise BasilError(
            "the compiled kernels need Numba, installed and giving NumPy's sin, cos and pow "
            "bits on this machine; install it with: pip install numba, or use "
            "backend='numpy'"
        )
    return False


def _resolve_seeds(episodes, seed, seeds) -> list[int]:
    if seeds is not None:
        seeds = [operator.index(s) for s in seeds]
        if episodes is not None and operator.index(episodes) != len(seeds):
            raise ValueError(f"episodes={episodes} but {len(seeds)} seeds were given")
        return seeds
    episodes = DEFAULT_EPISODES if episodes is None else operator.index(episodes)
    if episodes < 0:
        raise ValueError(f"episodes must be >= 0, got {episodes}")
    seed = operator.index(seed)
    return list(range(seed, seed + episodes))


def task_kernel(spec: TaskSpec):
    """The native kernel ``spec`` runs on, if it has one that fits its spaces; ``None``
    for a task that runs on Gymnasium's own envs.

    Example:
        >>> task_kernel(get_task("Acrobot-v1")).__name__, task_kernel(get_task("LunarLander-v3"))
        ('AcrobotKernel', None)
    """
    kernel = native_kernel(spec)
    if kernel is None or (spec.obs_dim, spec.n_actions) != (kernel.obs_dim, kernel.n_actions):
        return None
    return kernel


def _time_limit(spec: TaskSpec) -> int:
    return spec.time_limit()
