"""BASIL, the paper's Algorithm 1, written the way DEAP writes its algorithms.

Copy :func:`basil` and change it: what it uses of a toolbox is :class:`BasilToolbox`,
and :func:`~basil_gp.make_toolbox` registers all of it. Its arguments come in DEAP's
order (``eaSimple(population, toolbox, cxpb, mutpb, ngen, stats, halloffame, verbose)``);
BASIL's own follow as keywords.

Example:
    >>> import basil_gp as bg
    >>> tb = bg.make_toolbox("CartPole-v1", seed=0)
    >>> archive, logbook = bg.algorithms.basil(tb.population(n=20), tb, cxpb=0.5, mutpb=0.9,
    ...                                        ngen=3, n_elites=5, verbose=False)
    >>> len(logbook), logbook.select("gen")
    (3, [1, 2, 3])
    >>> best = bg.algorithms.select_final(archive, tb, episodes=10)
    >>> validation = bg.evaluate(best, "CartPole-v1", seeds=range(500_000, 500_010))
    >>> best.validation == float(validation.mean())
    True
"""

from __future__ import annotations

import math
import random
from collections.abc import Callable, Mapping, Sequence
from typing import Any, Protocol, runtime_checkable

import numpy as np
from deap import tools

from ..base.errors import ConfigError
from ..language.policy import Policy
from .archive import MapElites
from .evaluator import distinct_fittest

# A round of policy iteration starts from the best by validation of this many of the
# archive's fittest: on LunarLander-v3 the fittest by its search episodes (20 a
# generation, standard deviations over 100) read up to +81 while its validation mean
# stayed between -50 and +2
ITERATE_FROM = 4
LOG_FIELDS = ("gen", "nevals", "archive", "best", "mean", "return", "rules", "predicates", "val")


@runtime_checkable
class BasilToolbox(Protocol):
    """What :func:`basil` and :func:`select_final` use of a toolbox: the toolbox of
    :func:`~basil_gp.make_toolbox` has all of it, and a toolbox of your own needs no more.

    Attributes:
        rng: the ``random.Random`` that every random choice of the loop draws from.
        target: the validation mean at which a run stops (``None``: none).
        config: the settings; :func:`basil` reads ``lam`` (λ of the fitness) and, where
            its own arguments leave them unset, ``improve_every``, ``iterate_every``,
            ``improve_stall``, ``stall_rounds`` and ``restart``.

    A run on a step budget also calls ``steps_taken()``, the steps taken in Gymnasium's
    envs so far (make_toolbox's toolbox counts them through its ``map``).

    Example:
        >>> from basil_gp import make_toolbox
        >>> isinstance(make_toolbox("CartPole-v1"), BasilToolbox)
        True
    """

    rng: random.Random
    target: float | None
    config: Mapping[str, Any]

    def population(self, n: int) -> list[Policy]:
        """``n`` random policies."""
        ...

    def archive(self) -> MapElites:
        """A new, empty archive."""
        ...

    def evaluate_population(self, population: Sequence[Policy], generation: int) -> int:
        """Set the fitness of every policy on ``generation``'s episodes; the evaluations."""
        ...

    def validate(self, policies: Sequence[Policy], episodes: int | None = None) -> np.ndarray:
        """The mean return of each policy on the validation episodes. :func:`basil`
        validates the best elite every generation, often the same policy:
        make_toolbox's remembers each policy's mean, so asking again costs nothing."""
        ...

    def select_elites(self, archive: MapElites, k: int) -> list[Policy]:
        """The ``k`` elites bred from."""
        ...

    def clone(self, individual: Policy) -> Policy:
        """A deep copy."""
        ...

    def mate(self, ind1: Policy, ind2: Policy) -> tuple[Policy, Policy]:
        """Crossover, in place."""
        ...

    def mutate(self, individual: Policy) -> tuple[Policy]:
        """Mutation, in place."""
        ...

    def improve(self, policy: Policy, generation: int, rounds: int = 1) -> Policy | None:
        """Value-guided edits of ``policy``: a better policy, or ``None``."""
        ...

    def iterate(self, policy: Policy, generation: int) -> Policy | None:
        """A round of policy iteration from ``policy``: a better policy, or ``None``."""
        ...


def basil(
    population: list[Policy],
    toolbox: BasilToolbox,
    cxpb: float,
    mutpb: float,
    ngen: int,
    stats: tools.Statistics | None = None,
    halloffame: tools.HallOfFame | None = None,
    verbose: bool = True,
    *,
    archive: MapElites | None = None,
    n_elites: int | None = None,
    target: float | None = None,
    patience: int | None = None,
    start_gen: int = 1,
    logbook: tools.Logbook | None = None,
    on_generation: Callable | None = None,
    improve_every: int | None = None,
    iterate_every: int | None = None,
    improve_stall: int | None = None,
    restart: int | None = None,
    step_budget: int | None = None,
) -> tuple[MapElites, tools.Logbook]:
    """Evolve ``population`` into the quality-diversity ``archive`` (Algorithm 1).

    Pseudo-code::

        for g = start_gen .. ngen:
            evaluate every π in P on generation g's episodes (one batched call);
                fitness(π) = mean return − λ · predicates(π)
            for π in P: Q[d(π)] ← π  if the cell is empty or π is strictly fitter
            elites ← the top K of Q (toolbox.select_elites: behavioural twins once)
            every k generations, or after every s generations without progress:
                π* ← toolbox.improve (best elite) / toolbox.iterate (the best by
                     validation of the 4 fittest elites);
                Q[d(π*)] ← π*, and π* is bred from
            stop if the best elite's mean on the validation episodes reaches the
                target, or has not improved for `patience` generations, or (after
                breeding P') once the run's Gymnasium steps reach `step_budget`
            restart: after every r generations without progress, P' ← N random
                policies, and until progress the elites are the top K of P, not of Q
            P' ← copies of the elites
            while |P'| < N:
                π1, π2 ← two elites drawn at random
                child ← crossover(π1, π2) if rand < cxpb else a copy of π1 or π2
                child ← mutate(child)     if rand < mutpb
                P' ← P' + child
            P ← P'
        return Q, logbook

    Elites carried into the next generation are evaluated again on fresh episodes, and
    their new episodes are added to their old ones, so noise does not crown a lucky
    policy. Validation episodes (500,000 + i) are disjoint from the search episodes.

    Args:
        population: the initial policies (e.g. ``toolbox.population(n=200)``).
        toolbox: a :class:`BasilToolbox`, e.g. from :func:`basil_gp.make_toolbox`.
        cxpb: probability that a child is made by crossover.
        mutpb: probability that a child is mutated.
        ngen: the most generations.
        stats: DEAP statistics, compiled on the archive every generation.
        halloffame: a DEAP hall of fame, updated from the archive.
        verbose: print the logbook as it grows.
        archive: the :class:`MapElites` to fill (default: a new ``toolbox.archive()``).
        n_elites: K, the elites kept and bred from each generation (default: the
            paper's top quarter of the population).
        target: stop when the best elite's validation mean reaches it (default:
            ``toolbox.target``, the task's best possible return where it has one).
        patience: stop after this many generations without a better validation score.
        start_gen: first generation (a resumed run passes the next one).
        logbook: the logbook to extend (a resumed run passes its own).
        on_generation: ``f(gen, population, archive, logbook)`` called at the end of
            every generation with the next population (checkpoints, progress bars).
        improve_every: every this many generations, ``toolbox.improve(best, gen)`` may
            return a better policy, which joins the archive (default:
            ``toolbox.config["improve_every"]`` where the toolbox has one, else off).
        iterate_every: every this many generations, ``toolbox.iterate(start, gen)`` (a
            round of policy iteration on action values, :func:`basil_gp.search.surrogate.iterate`)
            may return a better policy, which joins the archive; ``start`` is the best
            by validation of the ``ITERATE_FROM`` fittest elites (default:
            ``toolbox.config["iterate_every"]`` where the toolbox has one, else off).
        improve_stall: after every this many generations in a row without a better
            validation score, ``toolbox.improve(best, gen, rounds=r)`` (``r``:
            ``toolbox.config["stall_rounds"]``, else 2) may return a better policy, which
            joins the archive and is bred from: a way out of a basin the genetic
            algorithm does not leave (default: ``toolbox.config["improve_stall"]``
            where the toolbox has one, else off).
        restart: after every this many generations in a row without a better
            validation score, the next population is random, and until the score
            improves the elites bred from are the fittest of the population itself
            (its own search, away from the archive's basin; everything still enters
            the archive, which keeps the best of all). Decided from the logbook alone,
            so a resumed run restarts where the uninterrupted one does (default:
            ``toolbox.config["restart"]`` where the toolbox has one, else off).
        step_budget: stop after the generation that brings the steps taken in
            Gymnasium's envs (``toolbox.steps_taken()``, the logbook's ``steps``) to this
            many; the next population is bred first, so a resumed run with a larger
            budget goes on as an uninterrupted one does (default: none). A budget in
            steps rather than generations gives a run whose episodes are short the
            generations it can afford, at the same cost, on any number of workers.

    Returns:
        ``(archive, logbook)``.

    Example:
        >>> from basil_gp import make_toolbox
        >>> tb = make_toolbox("CartPole-v1", seed=1)
        >>> archive, log = basil(tb.population(n=50), tb, cxpb=0.5, mutpb=0.5, ngen=20,
        ...                      verbose=False)
        >>> archive.best_elite.mean_return > 100
        True
    """
    settings = toolbox.config
    target = toolbox.target if target is None else target
    archive = toolbox.archive() if archive is None else archive
    n_elites = max(1, len(population) // 4) if n_elites is None else n_elites
    if improve_every is None:
        improve_every = settings.get("improve_every", 0)
    if iterate_every is None:
        iterate_every = settings.get("iterate_every", 0)
    if improve_stall is None:
        improve_stall = settings.get("improve_stall", 0)
    stall_rounds = settings.get("stall_rounds", 2)
    if restart is None:
        restart = settings.get("restart", 0)
    lam = float(settings["lam"])
    own = LOG_FIELDS + ("steps",)
    clash = sorted(set(stats.fields) & set(own)) if stats else []
    if clash:
        raise ConfigError(
            f"statistics field(s) {', '.join(clash)} clash with the logbook's own columns "
            f"({', '.join(own)}); register them under other names, e.g. 'avg'"
        )
    steps_taken = getattr(toolbox, "steps_taken", None) if step_budget else None
    if step_budget and not callable(steps_taken):
        raise ConfigError("a step budget needs a toolbox with steps_taken(), the steps "
                          "taken in Gymnasium's envs so far (make_toolbox's has it)")
    if logbook is None:
        logbook = tools.Logbook()
        counted = ("steps",) if steps_taken else ()
        logbook.header = LOG_FIELDS + counted + (tuple(stats.fields) if stats else ())
    spent = steps_so_far(logbook)  # a resumed run's steps, before this call's
    counted_from = steps_taken() if steps_taken else 0
    best_score, stale = progress_so_far(logbook, lam)
    size = len(population)

    for gen in range(start_gen, ngen + 1):
        # Evaluate the whole population in one batched call, then offer it to the archive.
        nevals = toolbox.evaluate_population(population, gen)
        archive.update(population)
        leader = archive.best_elite
        assert leader is not None  # the archive holds the population
        better = None
        if improve_every and gen % improve_every == 0:
            better = toolbox.improve(leader, gen)
        if improve_stall and stale and stale % improve_stall == 0:
            better = toolbox.improve(better or leader, gen, rounds=stall_rounds) or better
        if iterate_every and gen % iterate_every == 0:
            start = better or _best_validated(toolbox, archive.top(ITERATE_FROM), lam)
            better = toolbox.iterate(start, gen) or better
        if better is not None:
            archive.update([better])
        if halloffame is not None:
            halloffame.update(archive)

        # Early stop on validation episodes, never on the search episodes.
        best = archive.best_elite
        assert best is not None  # the archive holds the population
        val = float(toolbox.validate([best])[0])
        score = val - lam * best.complexity
        if score > best_score:
            best_score, stale = score, 0
        else:
            stale += 1
        if restart and stale > restart:  # a restarted search breeds from its own best
            elites = population_elites(population, n_elites)
        else:
            elites = toolbox.select_elites(archive, n_elites)
        if better is not None and all(e is not better for e in elites):
            elites = [better, *elites[:-1]]  # bred from, even where its cell kept another
        record = stats.compile(archive) if stats else {}
        logbook.record(
            gen=gen,
            nevals=nevals,
            archive=len(archive),
            mean=archive.stats.obj_mean,
            best=best.fitness.values[0],
            rules=len(best),
            predicates=best.complexity,
            val=val,
            **{"return": best.mean_return},
            **({"steps": spent + steps_taken() - counted_from} if steps_taken else {}),
            **record,
        )
        if verbose:
            print(logbook.stream)

        done = (target is not None and val >= target) or (
            patience is not None and stale >= patience
        )
        if not done and restart and stale and stale % restart == 0:
            population = toolbox.population(n=size)
        elif not done:
            population = _breed(toolbox, elites, size, cxpb, mutpb)
        if on_generation is not None:
            on_generation(gen, population, archive, logbook)
        if done or budget_spent(logbook, step_budget):
            break
    return archive, logbook


def _breed(toolbox: BasilToolbox, elites, size: int, cxpb: float, mutpb: float):
    """P' ← elites, then children of random elite pairs until |P'| = N; each child's
    ``parent`` is the index in P' of the elite its first rule comes from (the first
    parent where neither's is), so that its episodes can follow that elite's paths
    (:func:`basil_gp.evaluate`'s ``references``)."""
    rng = toolbox.rng
    offspring = [toolbox.clone(e) for e in elites]
    index = {id(e): i for i, e in enumerate(elites)}
    for elite in offspring:
        elite.parent = None
    while len(offspring) < size:
        parent1, parent2 = rng.choice(elites), rng.choice(elites)
        if rng.random() < cxpb:
            child, _ = toolbox.mate(toolbox.clone(parent1), toolbox.clone(parent2))
            if child[:1] != parent1[:1] and child[:1] == parent2[:1]:
                parent1 = parent2  # cut before the first rule: all of it is parent2's
        else:
            parent1 = rng.choice((parent1, parent2))
            child = toolbox.clone(parent1)
        if rng.random() < mutpb:
            (child,) = toolbox.mutate(child)
        del child.fitness.values
        child.parent = index[id(parent1)]  # its copy in P' is at the same index
        offspring.append(child)
    return offspring


def population_elites(population, k: int) -> list:
    """The ``k`` fittest of an evaluated population, behavioural twins counted once (as
    :func:`~basil_gp.search.toolbox.select_elites` counts them in an archive)."""
    return distinct_fittest(sorted(population, key=lambda p: -p.fitness.values[0]), k)


def _best_validated(toolbox: BasilToolbox, candidates: Sequence[Policy], lam: float) -> Policy:
    """The candidate with the best validation score (mean − λ · predicates), the first
    of equals: a round of policy iteration starts from it, not from a policy lucky on
    its few search episodes."""
    means = [float(m) for m in toolbox.validate(candidates)]
    scores = [m - lam * p.complexity for m, p in zip(means, candidates)]
    return candidates[max(range(len(candidates)), key=lambda i: (scores[i], -i))]


def steps_so_far(logbook) -> int:
    """The Gymnasium steps a logbook's run has taken (0 where it counts none).

    Example:
        >>> log = tools.Logbook()
        >>> log.record(gen=1, steps=1200); log.record(gen=2, steps=2500)
        >>> steps_so_far(log), steps_so_far(tools.Logbook())
        (2500, 0)
    """
    return int(logbook[-1].get("steps", 0)) if logbook is not None and len(logbook) else 0


def budget_spent(logbook, step_budget: int | None) -> bool:
    """Whether a logbook's run has taken the steps of ``step_budget`` (``None`` or 0:
    no budget, never spent).

    Example:
        >>> log = tools.Logbook()
        >>> log.record(gen=1, steps=1200)
        >>> budget_spent(log, 1000), budget_spent(log, 5000), budget_spent(log, None)
        (True, False, False)
    """
    return step_budget is not None and step_budget > 0 and steps_so_far(logbook) >= step_budget


def progress_so_far(logbook, lam: float) -> tuple[float, int]:
    """Best validation score and generations since it improved, from a logbook."""
    best, stale = -math.inf, 0
    for rec in logbook:
        score = rec["val"] - lam * rec["predicates"]
        if score > best:
            best, stale = score, 0
        else:
            stale += 1
    return best, stale


def select_final(
    archive: MapElites, toolbox: BasilToolbox, k: int = 10, episodes: int | None = None
) -> Policy:
    """The policy to report: of the ``k`` fittest elites, the best on validation episodes
    (validation mean − λ · predicates). It gets a ``validation`` attribute.

    Example:
        >>> from basil_gp import make_toolbox, parse
        >>> tb = make_toolbox("CartPole-v1", seed=0)
        >>> archive = tb.archive()
        >>> pop = [parse("if s[3] > 0 then 1 else 0"), parse("if s[2] > 0 then 1 else 0")]
        >>> tb.evaluate_population(pop, 1)
        2
        >>> _ = archive.update(pop)
        >>> select_final(archive, tb).validation > 100
        True
    """
    return select_finalists(archive, toolbox, 1, k, episodes)[0]


def select_finalists(
    archive: MapElites, toolbox: BasilToolbox, n: int, k: int = 10,
    episodes: int | None = None,
) -> list[Policy]:
    """The ``n`` best of the ``k`` fittest elites on validation episodes (validation
    mean − λ · predicates), best first, each different from the others once simplified
    (fewer where the elites hold fewer); :func:`select_final` is the first. Each is a
    clone with a ``validation`` attribute.

    Where the task has a best possible return (CartPole-v1: 500), each elite's score is
    bounded by it, and the elites are validated one by one, highest bound first, until
    no elite left could enter the ``n``; the choice is the one validating all of them
    gives. Otherwise all ``k`` are validated in one batch.

    Example:
        >>> from basil_gp import make_toolbox, parse
        >>> tb = make_toolbox("CartPole-v1", seed=0)
        >>> archive = tb.archive()
        >>> pop = [parse("if s[3] > 0 then 1 else 0"),
        ...        parse("if s[2] > 0 then 1 elif s[3] > 0 then 1 else 0")]
        >>> tb.evaluate_population(pop, 1)
        2
        >>> _ = archive.update(pop)
        >>> [len(p) for p in select_finalists(archive, tb, 2)]
        [1, 2]
    """
    from ..language.verify import simplify

    spec = getattr(toolbox, "spec", None)
    candidates = archive.top(k)
    keys = [simplify(c, spec).key() for c in candidates]
    lam = float(toolbox.config["lam"])
    best_return = getattr(spec, "max_return", None)
    means: dict[int, float] = {}

    def score(i: int) -> float:
        return means[i] - lam * candidates[i].complexity

    def chosen() -> list[int]:  # the finalists among the validated, best first
        picked, seen = [], set()
        for i in sorted(means, key=lambda i: (-score(i), i)):
            if keys[i] not in seen:
                seen.add(keys[i])
                picked.append(i)
        return picked[:n]

    if best_return is None:
        means.update(enumerate(map(float, toolbox.validate(candidates, episodes=episodes))))
    else:
        bounds = [best_return - lam * c.complexity for c in candidates]
        for i in sorted(range(len(candidates)), key=lambda i: (-bounds[i], i)):
            picked = chosen()
            if len(picked) == n and (-bounds[i], i) > (-score(picked[-1]), picked[-1]):
                break  # no elite left can score above the last finalist
            means[i] = float(toolbox.validate([candidates[i]], episodes=episodes)[0])
    finalists = []
    for i in chosen():
        finalist = toolbox.clone(candidates[i])
        finalist.validation = means[i]
        finalists.append(finalist)
    return finalists
