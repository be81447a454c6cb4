"""``make_toolbox``: a ``deap.base.Toolbox`` with everything BASIL needs registered."""

from __future__ import annotations

import builtins
import random
from collections.abc import Callable, Iterable, Sequence
from typing import Any

import numpy as np
from deap import base, tools

from ..base import tasks
from ..base.errors import ConfigError
from ..base.settings import TOOLBOX_SETTINGS, validate
from ..base.tasks import TaskProfile, TaskSpec, check_policy_fits, get_task, threshold_sets
from ..engine.rollouts import task_kernel
from ..engine.steps import CountingMap
from ..language.policy import Policy
from ..language.syntax import parse
from .archive import MapElites
from .descriptors import BehaviourDescriptor, StructureDescriptor
from .edits import improve
from .evaluator import (
    Evaluator,
    confirm_seeds,
    distinct_fittest,
    search_seeds,
    validation_seeds,
)
from .operators import DEFAULT_WEIGHTS, MUTATIONS, SearchSpace, crossover, mutate, random_policy
from .surrogate import iterate

# policy iteration's episodes: a stream of their own, apart from the edits' (keys 0..)
ITERATE_KEY = 1 << 20
# Cells along the mean |threshold| axis of the default archive: enough that the elites
# bred from each generation are many distinct policies even with one or two rules.
THRESHOLD_BINS = 40
# make_toolbox's keywords with their defaults, from the run schema (basil_gp.base.settings)
BASE_DEFAULTS: dict[str, Any] = {k: s.default for k, s in TOOLBOX_SETTINGS.items()}


def task_profile(task) -> TaskProfile:
    """The profile a run on ``task`` uses (:func:`basil_gp.base.tasks.task_profile`), with
    the engine's word on whether it runs on a native kernel.

    Example:
        >>> task_profile("LunarLander-v3").defaults["iterate_every"]
        1
    """
    spec = get_task(task)
    return tasks.task_profile(spec, native=task_kernel(spec) is not None)


def task_defaults(task) -> dict:
    """The default configuration for ``task``: the base defaults, those derived from
    the task (:func:`derived_defaults`), then the task's own (its profile's).

    Example:
        >>> defaults = task_defaults("CartPole-v1")
        >>> sorted(defaults) == sorted(BASE_DEFAULTS), defaults["descriptor"]
        (True, 'structure')
        >>> task_defaults("LunarLander-v3")["branch_hold"]
        15
    """
    defaults = task_profile(task).defaults
    return {**BASE_DEFAULTS, **{k: v for k, v in defaults.items() if k in BASE_DEFAULTS}}


def resolved_settings(task, **config) -> dict:
    """The settings :func:`make_toolbox` runs ``task`` with: the task's defaults
    (:func:`task_defaults`), then those of ``config`` that are not ``None``.

    Example:
        >>> s = resolved_settings("Acrobot-v1", lam=None, episodes=7)
        >>> s["lam"], s["episodes"]
        (0.25, 7)
    """
    return {**task_defaults(task), **{k: v for k, v in config.items() if v is not None}}


def derived_defaults(spec: TaskSpec) -> dict:
    """The toolbox settings ``spec`` gets by the rule of
    :func:`basil_gp.base.tasks.derived_defaults`, beneath those its profile documents:
    λ from the task's return scale where the profile gives none; on a task without a
    native kernel (any task a user brings), also policy iteration on action values every
    generation (``iterate_every=1``), branching at ``branch_points`` points of each
    episode and holding each action :data:`~basil_gp.base.tasks.HOLD_SECONDS` of
    simulated time (the env's ``render_fps``; one step where it has none), each value
    counting to the episode's end, and validation episodes from the time limit. Tasks
    with a native kernel keep the genetic algorithm and edits they are tuned for.

    Example:
        >>> derived_defaults(get_task("CartPole-v1"))
        {}
        >>> derived_defaults(get_task("CartPole-v1", env_kwargs={"sutton_barto_reward": True}))
        ... # doctest: +NORMALIZE_WHITESPACE
        {'iterate_every': 1, 'branch_points': 24, 'branch_horizon': 0, 'branch_hold': 15,
         'validation_episodes': 400}
    """
    profile = spec.profile
    documented = list(profile.defaults) if profile is not None else []
    derived = tasks.derived_defaults(spec, native=task_kernel(spec) is not None,
                                     documented=documented)
    return {k: v for k, v in derived.items() if k in BASE_DEFAULTS}


def sel_tournament(individuals: Sequence[Policy], k: int, rng: random.Random, tournsize: int = 3):
    """DEAP's tournament selection, drawing from ``rng`` instead of the global ``random``.

    Example:
        >>> population = [parse(f"if s[0] > {i} then 1 else 0") for i in range(5)]
        >>> for i, p in enumerate(population):
        ...     p.fitness.values = (float(i),)
        >>> chosen = sel_tournament(population, 3, random.Random(0), tournsize=5)
        >>> [p.fitness.values[0] for p in chosen]
        [4.0, 3.0, 4.0]
    """
    chosen = []
    for _ in range(k):
        aspirants = [rng.choice(individuals) for _ in range(tournsize)]
        chosen.append(max(aspirants, key=lambda ind: ind.fitness))
    return chosen


def make_toolbox(
    task, *, seed: int | None = None, map: Callable | None = None, **config
) -> base.Toolbox:
    """A DEAP toolbox for evolving rule-list policies on ``task``.

    Registered: ``clone`` (:meth:`Policy.clone <basil_gp.Policy.clone>`, a deep copy),
    ``individual``, ``population``, ``evaluate`` (one individual, DEAP style, on fixed
    search episodes), ``evaluate_population`` (the whole population in one batched call,
    on generation ``g``'s fresh episodes), ``validate`` (each policy's mean remembered in
    ``validated``), ``mate``, ``mutate``, ``select``, ``select_elites``, ``improve``
    (advantage-guided edits of one policy), ``iterate`` (a round of policy iteration on
    action values), ``map`` (the given ``map``, counting the steps taken in Gymnasium's
    envs), ``steps_taken`` (that count so far) and ``archive`` (a new :class:`MapElites`
    for the task). Also set: ``rng`` (the one ``random.Random`` every operator draws
    from), ``space``, ``spec``, ``profile`` (the task's
    :class:`~basil_gp.base.tasks.TaskProfile`), ``config``, ``target`` and ``validated``
    (the validation means so far, by policy key and episodes).

    Args:
        task: a Gymnasium id (``"my_envs:MyCar-v0"`` imports ``my_envs`` first), a
            :class:`TaskSpec` (:func:`~basil_gp.get_task` adds ``gymnasium.make``
            keyword arguments and names) or a zero-argument callable returning an env.
        seed: the run's seed; the same seed gives the same run, bit for bit.
        map: a ``map``-like callable for evaluation chunks (default: the builtin).
        **config: any key of :data:`BASE_DEFAULTS`, the toolbox settings of the run
            schema (:mod:`basil_gp.base.settings`: ``n_rules``, ``max_rules``, ``lam``,
            ``episodes``, ``descriptor`` ("structure", "behaviour" or a callable), ...;
            ``None``: the task's default).
            ``confirm=k, confirm_episodes=e``: every generation, the ``k`` fittest
            policies (newcomers and elites alike) are evaluated on ``e`` more episodes
            before they meet the archive (for noisy tasks; 0 turns it off).
            ``improve_every=k``: every ``k`` generations the best elite gets a round of
            advantage-guided edits (:mod:`basil_gp.search.edits`; 0 turns it off).
            ``improve_stall=k, stall_rounds=r``: after every ``k`` generations without
            progress on validation, the best elite gets up to ``r`` rounds of edits.
            ``restart=k``: after every ``k`` generations without progress, the search
            starts again from random policies (see :func:`~basil_gp.search.algorithms.basil`).
            ``iterate_every=k``: every ``k`` generations the best elite gets a round of
            policy iteration on action values (:func:`basil_gp.search.surrogate.iterate`).
            ``horizon=h``: the episodes that set fitness (``evaluate``,
            ``evaluate_population``) end after ``h`` steps, a failing policy's early;
            validation episodes keep the task's time limit (0: the task's limit).
            ``branch_points=n, branch_hold=h, branch_horizon=t``: the action values
            behind the edits and policy iteration branch at most ``n`` points of each
            episode, hold each action ``h`` steps and count ``t`` steps after (0: to
            the end; :func:`~basil_gp.engine.branch_values`: the tasks without a
            native kernel branch by replay, at Gymnasium's speed).
            ``chunk_size=c, jobs=j``: evaluations go to ``map`` as chunks of ``c``
            policies, their episodes split too where that makes fewer than ``j``
            jobs (a race, a validation); 0 and 1: all in one job.
            ``backend="gymnasium"``: run even a task with a native kernel on
            Gymnasium's own environments (the same returns, so the same archive).

    Example:
        >>> tb = make_toolbox("CartPole-v1", seed=0)
        >>> pop = tb.population(n=10)
        >>> tb.evaluate_population(pop, 1)
        10
        >>> archive = tb.archive()
        >>> archive.update(pop) > 0
        True
    """
    spec = get_task(task)
    unknown = set(config) - set(BASE_DEFAULTS)
    if unknown:
        raise ConfigError(
            f"unknown setting(s) {', '.join(sorted(unknown))}; "
            f"allowed: {', '.join(sorted(BASE_DEFAULTS))}"
        )
    profile = task_profile(spec)
    cfg = resolved_settings(spec, **config)
    seed = 0 if seed is None else int(seed)
    _check_config(cfg)

    thresholds = cfg["thresholds"] or threshold_sets(spec, n=cfg["n_thresholds"], seed=seed)
    if len(thresholds) != spec.obs_dim:
        raise ConfigError(f"thresholds has {len(thresholds)} sets; {spec.id} has {spec.obs_dim}")
    space = SearchSpace(
        thresholds=tuple(tuple(t) for t in thresholds),
        n_actions=spec.n_actions,
        n_rules=cfg["n_rules"],
        max_rules=cfg["max_rules"],
        max_predicates=cfg["max_predicates"],
        init_rules=cfg["init_rules"],
    )
    descriptor, bins, ranges = _descriptor(spec, profile, space, cfg)
    evaluator = Evaluator(
        task=spec,
        lam=float(cfg["lam"]),
        behaviour=bool(getattr(descriptor, "needs_behaviour", False)),
        chunk_size=int(cfg["chunk_size"]),
        jobs=int(cfg["jobs"]),
        max_batch=cfg["max_batch"],
        horizon=cfg["horizon"] or None,
        backend=cfg["backend"],
    )
    rng = random.Random(seed)
    weights = {**DEFAULT_WEIGHTS, **(cfg["mutation_weights"] or {})}

    tb = base.Toolbox()
    tb.rng, tb.space, tb.spec, tb.seed, tb.evaluator = rng, space, spec, seed, evaluator
    tb.validated = {}  # validation means, by policy and episodes (see _validate)
    tb.profile = profile
    tb.config = {**cfg, "thresholds": None, "seed": seed}
    tb.target = cfg["target"] if cfg["target"] is not None else spec.max_return
    counting = CountingMap(map if map is not None else builtins.map)
    tb.register("map", counting)
    tb.register("steps_taken", counting.taken)
    tb.register("clone", Policy.clone)  # a deep copy, without copy.deepcopy's dispatch
    tb.register("individual", random_policy, rng, space)
    tb.register("population", tools.initRepeat, list, tb.individual)
    tb.register(
        "evaluate", _evaluate_one, evaluator=evaluator, seeds=search_seeds(seed, 0, cfg["episodes"])
    )
    tb.register("evaluate_population", _evaluate_generation, toolbox=tb)
    tb.register("validate", _validate, toolbox=tb)
    tb.register("mate", crossover, rng=rng, space=space)
    tb.register("mutate", mutate, rng=rng, space=space, weights=weights)
    tb.register("select", sel_tournament, rng=rng, tournsize=cfg["tournsize"])
    tb.register("select_elites", select_elites)
    tb.register(
        "archive",
        MapElites,
        descriptor=descriptor,
        dims=bins,
        ranges=ranges,
        labels=getattr(descriptor, "labels", None),
        qd_score_offset=_qd_offset(spec, profile),
        seed=seed,
    )
    tb.register("seed_population", _seed_population, toolbox=tb)
    tb.register("improve", _improve_one, toolbox=tb)
    tb.register("iterate", _iterate_one, toolbox=tb)
    return tb


def _check_config(cfg: dict) -> None:
    """Each setting as the run schema allows it; a callable descriptor and the names
    of the mutation weights as make_toolbox allows them."""
    for keyword, value in cfg.items():
        if keyword == "descriptor" and callable(value):
            continue
        validate(keyword, value)
    weights = cfg["mutation_weights"] or {}
    bad = set(weights) - set(MUTATIONS)
    if bad:
        raise ConfigError(
            f"unknown mutation(s) {', '.join(sorted(bad))}; allowed: {', '.join(MUTATIONS)}"
        )


def _descriptor(spec: TaskSpec, profile: TaskProfile, space: SearchSpace, cfg: dict):
    kind = cfg["descriptor"]
    if callable(kind):
        bins = cfg["bins"]
        if bins is None or not hasattr(kind, "ranges"):
            raise ConfigError("a custom descriptor needs bins=... and a .ranges attribute")
        return kind, tuple(bins), tuple(kind.ranges)
    if kind == "behaviour":
        dims = profile.behaviour_dims
        labels = tuple(spec.variable_name(d) for d in dims)
        ranges = tuple(_span(space.thresholds[d]) for d in dims)
        bins = tuple(cfg["bins"] or (10,) * len(dims))
        return BehaviourDescriptor(dims=dims, labels=labels), bins, ranges
    top = max(abs(t) for values in space.thresholds for t in values) or 1.0
    rule_bins = space.max_rules
    bins = tuple(cfg["bins"] or (rule_bins, THRESHOLD_BINS))
    ranges = ((0.5, space.max_rules + 0.5), (0.0, top))
    return StructureDescriptor(), bins, ranges


def _span(values: Sequence[float]) -> tuple[float, float]:
    lo, hi = min(values), max(values)
    return (lo, hi) if hi > lo else (lo - 1.0, hi + 1.0)


def _qd_offset(spec: TaskSpec, profile: TaskProfile) -> float:
    """The lowest return of the task where known (so QD scores are positive)."""
    if profile.lowest_step_reward is None or spec.max_episode_steps is None:
        return 0.0
    return profile.lowest_step_reward * spec.max_episode_steps


def _evaluate_one(individual: Policy, *, evaluator: Evaluator, seeds) -> tuple[float]:
    evaluator([individual], seeds, merge=False)
    return individual.fitness.values


def _evaluate_generation(population: Sequence[Policy], generation: int, *, toolbox) -> int:
    """Generation ``generation``'s episodes for all; then ``confirm_episodes`` more for the
    ``confirm`` fittest, so a policy lucky on a few episodes does not take an archive cell
    and an elite's estimate sharpens fastest where it matters."""
    cfg = toolbox.config
    seeds = search_seeds(toolbox.seed, generation, cfg["episodes"])
    parents = [getattr(p, "parent", None) for p in population]
    references = [-1 if i is None else i for i in parents]
    n = toolbox.evaluator(population, seeds, map=toolbox.map, signatures=True,
                          references=references)
    if not cfg["confirm"] or not population:
        return n
    fittest = sorted(range(len(population)), key=lambda i: population[i].fitness.values[0],
                     reverse=True)[: cfg["confirm"]]
    extra = confirm_seeds(toolbox.seed, generation, cfg["confirm_episodes"], exclude=seeds)
    order, shared = _parents_first(fittest, references)
    return n + toolbox.evaluator([population[i] for i in order], extra, map=toolbox.map,
                                 references=shared)


def _parents_first(chosen: Sequence[int], references: Sequence[int]):
    """``chosen`` (indices into a population), those that are the reference of another
    of them first, and each one's reference as a place in that order (``-1``: none among
    them). The order changes no fitness; it lets a child follow its parent's paths.

    Example:
        >>> _parents_first([5, 2, 7], [-1, -1, -1, -1, -1, 7, -1, -1])
        ([7, 5, 2], [-1, 0, -1])
    """
    among = set(chosen)
    parents = {references[i] for i in chosen if references[i] in among}
    order = [i for i in chosen if i in parents] + [i for i in chosen if i not in parents]
    place = {i: k for k, i in enumerate(order)}
    return order, [place.get(references[i], -1) for i in order]


def _improve_one(policy: Policy, generation: int, *, toolbox, rounds: int = 1):
    """``rounds`` rounds of advantage-guided edits of ``policy`` on generation
    ``generation``'s own episodes (:func:`basil_gp.search.edits.improve`); the better policy,
    or ``None`` if no edit was kept."""
    better, log = improve(policy, toolbox, rounds, patience=rounds, key=generation)
    if not any(r["accepted"] for r in log):
        return None
    return _described(better, generation, toolbox=toolbox)


def _iterate_one(policy: Policy, generation: int, *, toolbox):
    """One round of policy iteration on action values from ``policy``
    (:func:`basil_gp.search.surrogate.iterate`, on generation ``generation``'s own episodes);
    the better policy, or ``None``."""
    better, record = iterate(policy, toolbox, key=ITERATE_KEY + generation)
    return _described(better, generation, toolbox=toolbox) if record["accepted"] else None


def _described(policy: Policy, generation: int, *, toolbox) -> Policy:
    """``policy`` with the mean visited state a behavioural descriptor places it by,
    from generation ``generation``'s episodes (as the population's), where the
    evaluator records behaviour and the policy has none (its fitness came from a race
    of returns alone)."""
    if toolbox.evaluator.behaviour and policy.behaviour is None:
        seeds = search_seeds(toolbox.seed, generation, toolbox.config["episodes"])
        _, states = toolbox.evaluator.returns([policy], seeds, map=toolbox.map, behaviour=True)
        policy.behaviour = tuple(float(v) for v in states[0])
    return policy


def _validate(policies: Sequence[Policy], *, toolbox, episodes: int | None = None) -> np.ndarray:
    """Mean return of each policy over the validation episodes (500,000 + i).

    Remembered in ``toolbox.validated`` (``{(policy.key(), episodes): mean}``): the
    episodes are the same every time, so a policy validated before on as many is not
    run again, and the final choice reuses what the generations measured. A run's
    checkpoint keeps them, so a resumed run takes the steps an uninterrupted one does.
    """
    n = episodes or toolbox.config["validation_episodes"]
    memo = toolbox.validated
    keys = [(p.key(), n) for p in policies]
    fresh = {key: p for key, p in zip(keys, policies) if key not in memo}  # once each
    if fresh:
        returns, _ = toolbox.evaluator.returns(list(fresh.values()), validation_seeds(n),
                                               map=toolbox.map)
        memo.update(zip(fresh, map(float, returns.mean(axis=1))))
    return np.array([memo[key] for key in keys], dtype=np.float64)


def select_elites(archive: MapElites, k: int) -> list[Policy]:
    """The ``k`` fittest elites, behavioural twins counted once.

    Twins (same :func:`~basil_gp.search.evaluator.episode_signature` on a generation's
    episodes) act alike: one has a rule that never fires, say, and the archive keeps it in
    a cell of its own. Noise crowns the luckiest of such a family many times over, and
    breeding from all of them would spend the elite slots on one behaviour. The fittest
    twin is chosen; the others only fill slots that distinct behaviours leave empty.

    Example:
        >>> tb = make_toolbox("CartPole-v1", seed=0, max_rules=3)
        >>> pop = [parse("if s[3] > 0 then 1 else 0"),
        ...        parse("if s[3] > 0 then 1 elif s[0] > 9 then 0 else 0"),
        ...        parse("if s[2] > 0 then 1 elif s[0] > 9 then 0 elif s[1] > 9 then 0 else 0")]
        >>> tb.evaluate_population(pop, 1)
        3
        >>> archive = tb.archive()
        >>> archive.update(pop)  # three cells: one, two and three rules
        3
        >>> [p.complexity for p in select_elites(archive, 2)]  # the twin of the first waits
        [1, 3]
        >>> [p.complexity for p in select_elites(archive, 3)]
        [1, 3, 2]
    """
    return distinct_fittest(archive.top(len(archive)), k)


def _seed_population(
    seeds: Iterable[Policy | str], n: int, *, toolbox, mutants: float = 0.5
) -> list[Policy]:
    """A population of ``n``: the hand-written ``seeds`` (text or policies), mutants of
    them for a ``mutants`` share, random policies for the rest."""
    spec, space, rng = toolbox.spec, toolbox.space, toolbox.rng
    originals = []
    for item in seeds:
        policy = parse(item, task=spec) if isinstance(item, str) else Policy(item, item.fallback)
        check_policy_fits(policy, spec)
        if not space.admits(policy):
            raise ConfigError(
                f"seed policy with {len(policy)} rules does not fit the search space "
                f"({space.min_rules}..{space.max_rules} rules, at most "
                f"{space.max_predicates} predicates per rule)"
            )
        originals.append(policy)
    population = [toolbox.clone(p) for p in originals[:n]]
    n_mutants = int(round(mutants * n)) if originals else 0
    while len(population) < min(n, len(originals) + n_mutants):
        (child,) = toolbox.mutate(toolbox.clone(rng.choice(originals)))
        population.append(child)
    while len(population) < n:
        population.append(toolbox.individual())
    return population
