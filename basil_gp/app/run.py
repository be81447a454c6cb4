"""One evolution run end to end: the toolbox, the algorithm, then the final choice
(edits, threshold tuning, simplification, pruning, the held-out test).

The CLI and notebooks call :func:`evolve`. Where the run lives on disk is
:mod:`~basil_gp.app.run_dir`; what it leaves there, :mod:`~basil_gp.app.artefacts`.
"""

from __future__ import annotations

import contextlib
import gc
import re
import time
from collections.abc import Callable, Iterator
from pathlib import Path

from ..base.files import read_policy_text
from ..engine.parallel import CHUNKS_PER_WORKER, chunk_size_for, n_workers
from ..engine.rollouts import warm_up
from ..language.policy import Policy
from ..language.verify import simplify
from ..search import algorithms
from ..search.archive import MapElites
from ..search.edits import improve
from ..search.evaluator import test_seeds
from ..search.pruning import prune
from ..search.toolbox import make_toolbox
from ..search.tuning import tune
from . import checkpoint
from .artefacts import RunResult, write_artefacts
from .config import RunConfig
from .run_dir import (
    check_out_dir,
    check_same_run,
    claim,
    load_run,
    restore_checkpoint,
    write_checkpoint,
)

# The final edits accept a round's best proposal at 1.0 standard errors of its paired
# gain, not the 1.5 of bg.improve's own default: their result must also match the chosen
# policy's fitness on the validation episodes to be kept. On Acrobot-v1 seeds 0-19 the
# lower bar raised 7 seeds and the worst from -80.75 to -79.42, and lowered 4 (by 0.25
# to 0.89; bench/results/NOTES.md).
FINAL_SIGNIFICANCE = 1.0

# Python's cyclic collector runs every 700 new container objects by default; a search makes
# millions of short-lived ones (policies, rules, tuples) that hold no cycles and go as
# their reference count drops, so the collections find nothing. See collections_deferred.
GC_THRESHOLD = 50_000


@contextlib.contextmanager
def collections_deferred(threshold: int = GC_THRESHOLD) -> Iterator[None]:
    """Within the block, the cyclic garbage collector ignores the objects that exist at
    its start (``gc.freeze``: the imported modules, compiled kernels and caches a full
    collection would otherwise walk each time) and runs once every ``threshold`` new
    objects rather than 700; both are restored at its end (objects frozen before it stay
    frozen). A run's results do not depend on when collections happen, only its time.

    Example:
        >>> import gc
        >>> before = gc.get_threshold()
        >>> with collections_deferred():
        ...     gc.get_threshold()[0]
        50000
        >>> gc.get_threshold() == before
        True
    """
    old, ours = gc.get_threshold(), gc.get_freeze_count() == 0
    if ours:
        gc.freeze()
    gc.set_threshold(threshold, *old[1:])
    try:
        yield
    finally:
        gc.set_threshold(*old)
        if ours:
            gc.unfreeze()


def default_out_dir(env: str) -> Path:
    """``runs/<env>-<timestamp>`` (a module-qualified id without its module).

    Example:
        >>> out = default_out_dir("CartPole-v1")
        >>> out.parent, out.name.startswith("CartPole-v1-")
        (PosixPath('runs'), True)
        >>> default_out_dir("my_envs:MyCar-v0").name.startswith("MyCar-v0-")
        True
    """
    name = re.sub(r"[^A-Za-z0-9_.-]", "_", env.rpartition(":")[2].replace("/", "-"))
    return Path("runs") / f"{name}-{time.strftime('%Y%m%d-%H%M%S')}"


@collections_deferred()
def evolve(
    config: RunConfig,
    out: str | Path,
    *,
    resume: bool = False,
    progress: Callable | None = None,
    map: Callable | None = None,
) -> RunResult:
    """Run (or resume) BASIL as ``config`` says, writing everything under ``out``.

    Nothing is written until the run can start (settings, task and seed policies
    checked); ``out`` must be new, empty or a directory of :func:`resume_config`'s kind.

    Args:
        config: the run's settings; on resume, the run's own config (from
            :func:`resume_config`), or ``RunConfig(env="")`` for the stored one.
        out: the run directory (``config.json``, ``checkpoint.json``, artefacts).
        resume: continue the run whose checkpoint (or, before the first one, whose
            ``config.json``) is in ``out``; the result is exactly the one an
            uninterrupted run with the same seed gives.
        progress: ``f(gen, record, archive)`` after every generation.
        map: a map for evaluation chunks (a process pool, Dask); default: in process.

    Example:
        >>> import tempfile
        >>> out = Path(tempfile.mkdtemp()) / "run"
        >>> config = RunConfig(env="CartPole-v1", population=10, generations=2,
        ...                    validation_episodes=10, test_episodes=10)
        >>> result = evolve(config, out)
        >>> result.generations, len(result.test_returns)
        (2, 10)
        >>> sorted(path.name for path in out.iterdir())  # doctest: +NORMALIZE_WHITESPACE
        ['archive.json', 'archive.png', 'best.basil', 'checkpoint.json', 'config.json',
         'logbook.csv', 'progress.png', 'report.md']
    """
    out = Path(out)
    state = None
    if resume:
        stored, state = load_run(out)
        config = config if config.env else stored
        check_same_run(config.with_defaults(), stored, out)  # stored with its task's
    else:
        check_out_dir(out)
    config.check()
    spec = config.task()
    config = config.with_defaults(spec)
    config.check()
    assert config.population is not None and config.generations is not None  # defaults set
    assert config.test_elites is not None
    toolbox = run_toolbox(config, spec, map)
    patience = config.patience  # the task's, set by with_defaults (None: none)
    finished = False
    if state is None:
        population = _initial_population(config, toolbox)
        archive, logbook, start = toolbox.archive(), None, 1
        toolbox_elapsed = toolbox_cpu = 0.0
        if not resume:
            claim(out, config)
    else:
        population, archive, logbook = restore_checkpoint(state, toolbox, out)
        start = state["generation"] + 1
        finished = state["finished"] and (
            state.get("stopped", True) or start > config.generations
            or algorithms.budget_spent(logbook, config.step_budget)
        )
        toolbox_elapsed, toolbox_cpu = state["elapsed"], state["cpu"]

    warm_up(spec)  # the compiled kernels load once per process, before the clock starts
    started, cpu_started = time.perf_counter(), time.process_time()
    latest: dict = {}
    config_data = config.to_dict()  # a deep copy: made once, not every generation

    def snapshot(gen, population, archive, logbook, finished=False) -> checkpoint.Frozen:
        return checkpoint.freeze(
            config=config_data,
            generation=gen,
            population=population,
            archive=archive,
            logbook=logbook,
            rng=toolbox.rng,
            elapsed=toolbox_elapsed + time.perf_counter() - started,
            cpu=toolbox_cpu + time.process_time() - cpu_started,
            finished=finished,
            validated=toolbox.validated,
        )

    def on_generation(gen, population, archive, logbook):
        # Captured now (written out only when a checkpoint is due): the next generation
        # evaluates this population in place.
        latest["state"] = snapshot(gen, population, archive, logbook)
        latest["population"] = population
        if gen % config.checkpoint_every == 0:
            write_checkpoint(out, latest["state"].data())
        if progress is not None:
            progress(gen, logbook[-1], archive)

    if not finished:
        try:
            archive, logbook = algorithms.basil(
                population,
                toolbox,
                cxpb=config.cxpb,
                mutpb=config.mutpb,
                ngen=config.generations,
                archive=archive,
                n_elites=config.n_elites(),
                verbose=False,
                target=config.target,
                patience=patience,
                step_budget=config.step_budget or None,
                start_gen=start,
                logbook=logbook,
                on_generation=on_generation,
            )
        except KeyboardInterrupt:
            if "state" in latest:  # the last complete generation
                write_checkpoint(out, latest["state"].data())
            raise
    search_time = toolbox_elapsed + time.perf_counter() - started
    search_cpu = toolbox_cpu + time.process_time() - cpu_started
    generations = logbook[-1]["gen"] if logbook else 0
    if not finished:  # a finished run's checkpoint stays as it is
        final = snapshot(generations, latest.get("population", population), archive, logbook,
                         True).data()
        final.update(elapsed=search_time, cpu=search_cpu,
                     stopped=_stopped(logbook, toolbox, config, patience))
        write_checkpoint(out, final)

    final_started, final_cpu = time.perf_counter(), time.process_time()
    starts = config.improve_starts  # the task's, set by with_defaults
    assert starts is not None
    finalists = algorithms.select_finalists(archive, toolbox, starts, k=10 * starts)
    chosen, edits = _improve_best(finalists, toolbox, config, spec)
    chosen, tuning = _tune(chosen, toolbox, config, spec)
    best = simplify(chosen, spec)  # the same action on every state, fewer predicates
    best, best.validation = prune(best, toolbox, chosen.validation)
    # the final choice, its edits and its tuning are search, too
    search_time += time.perf_counter() - final_started
    search_cpu += time.process_time() - final_cpu
    best.mean_return = chosen.mean_return  # of the search episodes, before any pruning
    seeds = test_seeds(config.test_episodes)
    test_returns = toolbox.evaluator.returns([best], seeds, map=toolbox.map)[0][0]
    best.test = {"mean": float(test_returns.mean()), "std": float(test_returns.std())}
    _test_elites(archive, toolbox, seeds, config.test_elites)
    result = RunResult(
        best, test_returns, archive, logbook, generations, search_time, out, config, edits,
        search_cpu, tuning,
    )
    write_artefacts(result)
    return result


def run_toolbox(config: RunConfig, spec, map: Callable | None = None):
    """The toolbox :func:`evolve` searches with: ``config``'s settings (with its task's
    defaults already set) on ``spec``, its evaluations chunked for ``map``'s workers.

    Example:
        >>> config = RunConfig(env="CartPole-v1")
        >>> spec = config.task()
        >>> run_toolbox(config.with_defaults(spec), spec).config["lam"]
        1.0
    """
    assert config.population is not None  # with_defaults set it
    chunk_size = chunk_size_for(config.population, n_workers(map)) if map is not None else 0
    jobs = n_workers(map) * CHUNKS_PER_WORKER if map is not None else 1
    return make_toolbox(spec, seed=config.seed, map=map, chunk_size=chunk_size, jobs=jobs,
                        **config.toolbox_settings())


def _stopped(logbook, toolbox, config: RunConfig, patience: int | None) -> bool:
    """Whether the search stopped on its target or its patience (not on its last
    generation): more generations would not continue it."""
    if not len(logbook):
        return False
    target = toolbox.target if config.target is None else config.target
    _, stale = algorithms.progress_so_far(logbook, toolbox.evaluator.lam)
    reached = target is not None and logbook[-1]["val"] >= target
    return bool(reached or (patience is not None and stale >= patience))


def _improve_best(finalists: list[Policy], toolbox, config: RunConfig,
                  spec) -> tuple[Policy, list[dict]]:
    """Each finalist after the edits (:func:`_improve`): the best by validation fitness
    (the first of equals), with its edits' log. The edits go further from some starts
    than from others, and a start is one of the best by validation, not the best."""
    lam = toolbox.evaluator.lam
    results = [_improve(f, toolbox, config, spec) for f in finalists]
    scores = [p.validation - lam * p.complexity for p, _ in results]
    return results[max(range(len(results)), key=lambda i: (scores[i], -i))]


def _improve(chosen: Policy, toolbox, config: RunConfig, spec) -> tuple[Policy, list[dict]]:
    """The chosen policy after advantage-guided edits, kept only if its validation
    fitness is at least the chosen one's; and the edits' log (kept edits the validation
    check undid are marked ``undone``)."""
    rounds = config.improve  # the task's, set by with_defaults
    if not rounds:
        return chosen, []
    improved, log = improve(simplify(chosen, spec), toolbox, rounds,  # dead rules freed first
                            significance=FINAL_SIGNIFICANCE)
    return _validated(improved, chosen, log, toolbox)


def _tune(chosen: Policy, toolbox, config: RunConfig, spec) -> tuple[Policy, list[dict]]:
    """The chosen policy after threshold tuning (:func:`~basil_gp.search.tuning.tune`),
    kept only if its validation fitness is at least the chosen one's; and the tuning's
    log. A policy at the task's best possible return is not tuned."""
    rounds = config.tune  # the task's, set by with_defaults
    if not rounds or (spec.max_return is not None and chosen.validation >= spec.max_return):
        return chosen, []
    tuned, log = tune(simplify(chosen, spec), toolbox, rounds)
    return _validated(tuned, chosen, log, toolbox)


def _validated(changed: Policy, chosen: Policy, log: list[dict],
               toolbox) -> tuple[Policy, list[dict]]:
    """``changed`` (the chosen policy after a final local search that logged ``log``),
    if the search kept a change and the validation episodes confirm it (a fitness at
    least the chosen one's); else ``chosen``, the kept changes marked ``undone``."""
    if not any(r["accepted"] for r in log):
        return chosen, log
    changed.validation = float(toolbox.validate([changed])[0])
    lam = toolbox.evaluator.lam
    score = changed.validation - lam * changed.complexity
    if score < chosen.validation - lam * chosen.complexity:
        return chosen, [{**r, "undone": r["accepted"]} for r in log]
    return changed, log


def _initial_population(config: RunConfig, toolbox) -> list[Policy]:
    if not config.init:
        return toolbox.population(n=config.population)
    texts = [read_policy_text(path) for path in config.init]
    return toolbox.seed_population(texts, config.population)


def _test_elites(archive: MapElites, toolbox, seeds, limit: int) -> None:
    """The held-out test of the ``limit`` fittest elites (in archive.json): it costs as
    many episodes per elite as the best policy's, so none on Gymnasium's envs."""
    elites = archive.top(limit)
    if not elites:
        return
    returns, _ = toolbox.evaluator.returns(elites, seeds, map=toolbox.map)
    for elite, row in zip(elites, returns):
        elite.test = {"mean": float(row.mean()), "std": float(row.std())}
