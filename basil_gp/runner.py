"""One evolution run end to end: toolbox, algorithm, checkpoints and artefacts.

The faces (CLI, notebooks) call :func:`evolve`; the core knows nothing of files.
"""

from __future__ import annotations

import csv
import io
import json
import re
import time
from collections.abc import Callable
from dataclasses import dataclass, field, fields, replace
from pathlib import Path

import numpy as np

from . import algorithms, checkpoint
from ._text import plural
from .archive import MapElites
from .checkpoint import CHECKPOINT, OLD_CHECKPOINT
from .config import RunConfig
from .engine.evaluate import warm_up
from .errors import BasilError, ConfigError, PolicyTaskError
from .evaluation import test_seeds
from .improve import improve
from .io import write_atomic
from .language import unparse
from .parallel import CHUNKS_PER_WORKER, chunk_size_for, n_workers
from .policy import Policy
from .tasks import check_policy_fits
from .toolbox import make_toolbox
from .verify import simplify

CONFIG = "config.json"


class RunDirError(BasilError):
    """An output directory that cannot take this run, or a checkpoint that cannot be read.

    Example:
        >>> import tempfile
        >>> read_checkpoint(tempfile.mkdtemp())  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        basil_gp.runner.RunDirError: ... holds no checkpoint (checkpoint.json); nothing to resume
    """


@dataclass
class RunResult:
    """What a finished run leaves: the chosen policy, its test figures and the archive.

    Example:
        >>> from basil_gp.language import parse
        >>> result = RunResult(
        ...     best=parse("if s[2] > 0 then 1 else 0"), test_returns=np.array([500.0, 480.0]),
        ...     archive=None, logbook=None, generations=5, wall_time=1.5,
        ...     out=Path("runs/demo"), config=RunConfig(env="CartPole-v1"))
        >>> result.test_mean, result.test_std
        (490.0, 10.0)
    """

    best: Policy
    test_returns: np.ndarray
    archive: MapElites
    logbook: object
    generations: int
    wall_time: float
    out: Path
    config: RunConfig
    edits: list = field(default_factory=list)
    cpu_time: float | None = None

    @property
    def test_mean(self) -> float:
        """Mean return of the best policy over the held-out test episodes."""
        return float(np.mean(self.test_returns))

    @property
    def test_std(self) -> float:
        """Standard deviation of those returns."""
        return float(np.std(self.test_returns))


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
        _check_same_run(config, stored, out)
    else:
        check_out_dir(out)
    config.check()
    spec = config.task()
    config = config.with_defaults(spec)
    config.check()
    assert config.population is not None and config.generations is not None  # defaults set
    chunk_size = chunk_size_for(config.population, n_workers(map)) if map is not None else 0
    jobs = n_workers(map) * CHUNKS_PER_WORKER if map is not None else 1
    toolbox = make_toolbox(
        spec, seed=config.seed, map=map, chunk_size=chunk_size, jobs=jobs,
        **config.toolbox_settings()
    )
    patience = config.patience if config.patience is not None else _default_patience(spec)
    finished = False
    if state is None:
        population = _initial_population(config, toolbox)
        archive, logbook, start = toolbox.archive(), None, 1
        toolbox_elapsed = toolbox_cpu = 0.0
        if not resume:
            _claim(out, config)
    else:
        population, archive, logbook = restore_checkpoint(state, toolbox, out)
        start = state["generation"] + 1
        finished = state["finished"] and (
            state.get("stopped", True) or start > config.generations
        )
        toolbox_elapsed, toolbox_cpu = state["elapsed"], state["cpu"]

    warm_up(spec)  # the compiled kernels load once per process, before the clock starts
    started, cpu_started = time.perf_counter(), time.process_time()
    latest: dict = {}

    def snapshot(gen, population, archive, logbook, finished=False) -> checkpoint.Frozen:
        return checkpoint.freeze(
            config=config.to_dict(),
            generation=gen,
            population=population,
            archive=archive,
            logbook=logbook,
            rng=toolbox.rng,
            elapsed=toolbox_elapsed + time.perf_counter() - started,
            cpu=toolbox_cpu + time.process_time() - cpu_started,
            finished=finished,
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
                archive,
                ngen=config.generations,
                cxpb=config.cxpb,
                mutpb=config.mutpb,
                n_elites=config.n_elites(),
                verbose=False,
                target=config.target,
                patience=patience,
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

    chosen = algorithms.select_final(archive, toolbox)
    edits_started, edits_cpu = time.perf_counter(), time.process_time()
    chosen, edits = _improve(chosen, toolbox, config, spec)
    best = simplify(chosen, spec)  # the same action on every state, fewer predicates
    best, best.validation = prune(best, toolbox, chosen.validation)
    search_time += time.perf_counter() - edits_started  # the edits are search, too
    search_cpu += time.process_time() - edits_cpu
    best.mean_return = chosen.mean_return  # of the search episodes, before any pruning
    seeds = test_seeds(config.test_episodes)
    test_returns = toolbox.evaluator.returns([best], seeds, map=toolbox.map)[0][0]
    best.test = {"mean": float(test_returns.mean()), "std": float(test_returns.std())}
    _test_elites(archive, toolbox, seeds, _test_elites_limit(config, spec))
    result = RunResult(
        best, test_returns, archive, logbook, generations, search_time, out, config, edits,
        search_cpu,
    )
    write_artefacts(result)
    return result


def _stopped(logbook, toolbox, config: RunConfig, patience: int | None) -> bool:
    """Whether the search stopped on its target or its patience (not on its last
    generation): more generations would not continue it."""
    if not len(logbook):
        return False
    target = toolbox.target if config.target is None else config.target
    _, stale = algorithms._progress_so_far(logbook, toolbox.evaluator.lam)
    reached = target is not None and logbook[-1]["val"] >= target
    return bool(reached or (patience is not None and stale >= patience))


# MountainCar-v0: twice its restart (toolbox.TASK_DEFAULTS), so a restarted search has as
# long to climb as the first
DEFAULT_PATIENCE = {"MountainCar-v0": 120, "Acrobot-v1": 50}
# Rounds of advantage-guided edits of the final policy (basil_gp.improve), where they pay
DEFAULT_IMPROVE = {"Acrobot-v1": 8}


def _improve(chosen: Policy, toolbox, config: RunConfig, spec) -> tuple[Policy, list[dict]]:
    """The chosen policy after advantage-guided edits, kept only if its validation
    fitness is at least the chosen one's; and the edits' log (kept edits the validation
    check undid are marked ``undone``)."""
    rounds = config.improve if config.improve is not None else DEFAULT_IMPROVE.get(spec.id, 0)
    if not rounds:
        return chosen, []
    improved, log = improve(simplify(chosen, spec), toolbox, rounds)  # dead rules freed first
    if not any(r["accepted"] for r in log):
        return chosen, log
    improved.validation = float(toolbox.validate([improved])[0])
    lam = toolbox.evaluator.lam
    kept = improved.validation - lam * improved.complexity
    if kept < chosen.validation - lam * chosen.complexity:
        return chosen, [{**r, "undone": r["accepted"]} for r in log]
    return improved, log


def prune(policy: Policy, toolbox, validation: float) -> tuple[Policy, float]:
    """``policy`` without the predicates it does not need on the validation episodes.

    One pass over the predicates, in order: each in turn goes (a rule of one predicate
    goes whole) if the policy without it has a validation mean no lower than the
    policy's own ``validation`` mean, so the pass costs one validation per predicate
    (on LunarLander-v3, 200 episodes each), not one per candidate and removal. A rule
    that tells apart no validation state, or a second predicate that never decides,
    goes: CartPole-v1 searches that stop at their target on a policy of three
    predicates end at two, still 500 on every test episode. A choice made on
    validation episodes only; the one that is kept is returned with its mean.

    Example:
        >>> from basil_gp import make_toolbox, parse
        >>> tb = make_toolbox("CartPole-v1", seed=0, validation_episodes=50)
        >>> p = parse("if s[1] < -0.4 and s[2] < 0.2 then 1 elif s[2] > 0.02 then 1 else 0")
        >>> smaller, mean = prune(p, tb, float(tb.validate([p])[0]))
        >>> print(unparse(smaller), end="")
        if s[1] < -0.4 then 1
        elif s[2] > 0.02 then 1
        else 0
        >>> mean
        500.0
    """
    current, position = policy, 0  # position: of the predicate, counted over all rules
    while position < current.complexity and current.complexity > 1:
        i, k = _locate(current, position)
        if len(current) == 1 and len(current[i].predicates) == 1:
            break  # the last predicate of the last rule stays
        candidate = _without(current, i, k)
        mean = float(toolbox.validate([candidate])[0])
        if mean >= validation:
            # what the dropped predicate leaves for simplify goes too (no action
            # changes); the next predicate has moved into this position
            current, validation = simplify(candidate, toolbox.spec), mean
        else:
            position += 1
    return current, validation


def _locate(policy: Policy, position: int) -> tuple[int, int]:
    """``(rule, predicate)`` of the predicate at ``position``, counted over all rules."""
    for i, rule in enumerate(policy):
        if position < len(rule.predicates):
            return i, position
        position -= len(rule.predicates)
    raise IndexError(position)


def _without(policy: Policy, i: int, k: int) -> Policy:
    """``policy`` without predicate ``k`` of rule ``i`` (without the rule if it was the
    rule's only one)."""
    rules = list(policy)
    rule = rules[i]
    predicates = rule.predicates[:k] + rule.predicates[k + 1 :]
    if predicates:
        rules[i] = type(rule)(predicates, rule.action)
    else:
        del rules[i]
    return Policy(rules, policy.fallback)


def _default_patience(spec) -> int | None:
    """Generations without progress before stopping (none where a target exists)."""
    return None if spec.max_return is not None else DEFAULT_PATIENCE.get(spec.id, 60)


def _initial_population(config: RunConfig, toolbox) -> list[Policy]:
    if not config.init:
        return toolbox.population(n=config.population)
    from .cli_io import read_policy_text  # a face helper: reading user files

    texts = [read_policy_text(path) for path in config.init]
    return toolbox.seed_population(texts, config.population)


# Only the fittest elites get the held-out test in archive.json (it costs as many
# episodes per elite as the best policy's), fewer where episodes are slow to run;
# test_elites says otherwise.
TEST_ELITES = 50
GYMNASIUM_TEST_ELITES = 5  # a task on Gymnasium's envs: a thousand episodes cost minutes


def _test_elites_limit(config: RunConfig, spec) -> int:
    """How many elites, fittest first, get the held-out test."""
    if config.test_elites is not None:
        return config.test_elites
    from .engine.evaluate import task_kernel

    return TEST_ELITES if task_kernel(spec) is not None else GYMNASIUM_TEST_ELITES


def _test_elites(archive: MapElites, toolbox, seeds, limit: int) -> None:
    elites = archive.top(limit)
    returns, _ = toolbox.evaluator.returns(elites, seeds, map=toolbox.map)
    for elite, row in zip(elites, returns):
        elite.test = {"mean": float(row.mean()), "std": float(row.std())}


# Settings that may change when a run resumes: they do not change its result.
RESUMABLE = ("generations", "workers", "dask", "checkpoint_every")


def check_out_dir(out: Path) -> None:
    """Refuse an ``--out`` that holds a run, other files, or is not a directory.

    Example:
        >>> import tempfile
        >>> folder = Path(tempfile.mkdtemp())
        >>> _ = (folder / "notes.md").write_text("mine")
        >>> check_out_dir(folder)  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        basil_gp.runner.RunDirError: ... holds files that are not a basil run (notes.md); ...
    """
    if (out / CONFIG).exists() or (out / CHECKPOINT).exists():
        try:
            held = json.loads((out / CONFIG).read_text(encoding="utf-8"))
            held = held if isinstance(held, dict) else {}
        except (OSError, ValueError):
            held = {}
        what = f"a {held.get('env', 'different')} run (seed {held.get('seed', '?')})"
        raise RunDirError(
            f"{out} already holds {what}; continue it with 'basil evolve --resume {out}' "
            "or choose another --out directory"
        )
    if out.is_dir():
        try:
            names = sorted(p.name for p in out.iterdir())
        except OSError as exc:
            raise RunDirError(f"cannot use {out} as the run directory: {exc.strerror}") from None
        if names:
            listed = ", ".join(names[:3]) + (", ..." if len(names) > 3 else "")
            raise RunDirError(
                f"{out} holds files that are not a basil run ({listed}); a run would "
                "overwrite them: choose a new or empty --out directory"
            )
    elif out.exists() or out.is_symlink():
        raise RunDirError(f"{out} exists and is not a directory; choose another --out")


def _claim(out: Path, config: RunConfig) -> None:
    """Make ``out`` this run's directory (checked by :func:`check_out_dir`)."""
    try:
        out.mkdir(parents=True, exist_ok=True)
        write_atomic(out / CONFIG, json.dumps(config.to_dict(), indent=1) + "\n")
    except OSError as exc:
        raise RunDirError(
            f"cannot create the run directory {out}: {exc.strerror or exc}; choose another --out"
        ) from None


def load_run(out: str | Path) -> tuple[RunConfig, dict | None]:
    """The config of the run in ``out`` and its checkpoint (``None`` before the first).

    A run killed before its first checkpoint left only ``config.json``: it resumes from
    generation 0.

    Example:
        >>> import tempfile
        >>> load_run(tempfile.mkdtemp())  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        basil_gp.runner.RunDirError: ... holds no basil run (no config.json); nothing to resume
    """
    out = Path(out)
    if (out / CHECKPOINT).exists():
        state = read_checkpoint(out)
        return _config_from(state["config"], out / CHECKPOINT), state
    if (out / OLD_CHECKPOINT).exists():
        raise RunDirError(
            f"{out} holds a checkpoint of an older basil-gp ({OLD_CHECKPOINT}), a pickle, which "
            "basil no longer reads (loading one can run any code); delete it and "
            f"'basil evolve --resume {out}' starts the run again from generation 0"
        )
    if not out.is_dir():
        raise RunDirError(f"{out} is not a directory; nothing to resume")
    path = out / CONFIG
    if not path.exists():
        raise RunDirError(f"{out} holds no basil run (no {CONFIG}); nothing to resume")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise RunDirError(f"cannot read {path}: {exc}") from None
    return _config_from(data, path), None


def _config_from(data, path: Path) -> RunConfig:
    if not isinstance(data, dict):
        raise RunDirError(f"{path} holds no run config")
    known = {f.name for f in fields(RunConfig)}
    unknown = sorted(set(data) - known)
    if unknown or not isinstance(data.get("env"), str) or not data["env"]:
        raise RunDirError(f"{path} holds no valid run config (keys {', '.join(unknown) or 'env'})")
    config = RunConfig(**data)
    try:
        config.check()
    except ConfigError as exc:
        raise RunDirError(f"{path} holds an invalid run config: {exc}") from None
    return config


def resume_config(out: str | Path, flags: dict) -> tuple[RunConfig, list[str]]:
    """The run's config with the settings of ``flags`` that may change on resume.

    A flag that equals the run's setting is fine; :data:`RESUMABLE` ones (more
    generations, other workers) are applied; any other is a :class:`ConfigError`.

    Returns:
        The config and, in words, what changed.

    Example:
        >>> import tempfile
        >>> out = Path(tempfile.mkdtemp())
        >>> _claim(out, RunConfig(env="CartPole-v1", generations=5))
        >>> config, applied = resume_config(out, {"generations": 8, "seed": 0})
        >>> config.generations, applied
        (8, ['generations 5 -> 8'])
        >>> resume_config(out, {"population": 50})  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        basil_gp.errors.ConfigError: population 50 conflicts with the run in ...
    """
    stored, state = load_run(out)
    changes, applied = {}, []
    for key, value in flags.items():
        held = getattr(stored, key)
        if value == held or (key == "init" and list(value) == list(held)):
            continue
        if key not in RESUMABLE:
            allowed = ", ".join("--" + k.replace("_", "-") for k in RESUMABLE)
            raise ConfigError(
                f"{key} {value!r} conflicts with the run in {out} ({key} {held!r}); a resumed "
                f"run keeps its settings; only {allowed} may change"
            )
        changes[key] = value
        applied.append(f"{key} {held!r} -> {value!r}".replace("'", ""))
    config = replace(stored, **changes)
    config.check()
    if state is not None and "generations" in changes:
        _check_more_generations(config, state, out)
    return config, applied


def _check_more_generations(config: RunConfig, state: dict, out: str | Path) -> None:
    reached = state["generation"]
    if config.generations < reached:
        raise ConfigError(
            f"the run in {out} already reached generation {reached}; "
            f"--generations {config.generations} would undo it"
        )
    if state["finished"] and state.get("stopped", True) and config.generations > reached:
        raise ConfigError(
            f"the run in {out} stopped at generation {reached} (its target reached or no "
            "progress for its patience); more generations would not continue it"
        )


def _check_same_run(config: RunConfig, stored: RunConfig, out: Path) -> None:
    """On resume, ``config`` may differ from the stored one only in :data:`RESUMABLE`."""
    mine, theirs = config.to_dict(), stored.to_dict()
    differ = [k for k in mine if mine[k] != theirs[k] and k not in RESUMABLE]
    if differ:
        raise ConfigError(
            f"the config differs from the run in {out} in {', '.join(differ)}; "
            "a resumed run keeps its settings"
        )


def read_checkpoint(out: str | Path) -> dict:
    """The state in ``out/checkpoint.json`` (checked), or a :class:`RunDirError`.

    Example:
        >>> import tempfile
        >>> out = Path(tempfile.mkdtemp())
        >>> _ = (out / CHECKPOINT).write_text("not json")
        >>> read_checkpoint(out)  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        basil_gp.runner.RunDirError: the checkpoint ... is not valid: it is not JSON (...); ...
    """
    path = Path(out) / CHECKPOINT
    if not path.exists():
        raise RunDirError(f"{out} holds no checkpoint ({CHECKPOINT}); nothing to resume")
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise RunDirError(f"cannot read the checkpoint {path}: {exc.strerror}") from None
    try:
        return checkpoint.decode(data.decode("utf-8"))
    except UnicodeDecodeError:
        raise _invalid(path, "it is not text") from None
    except checkpoint.CheckpointError as exc:
        raise _invalid(path, exc) from None


def restore_checkpoint(state: dict, toolbox, out: Path):
    """Population, archive and logbook of a checkpoint read by :func:`read_checkpoint`."""
    try:
        population, archive, logbook = checkpoint.restore(state, toolbox)
        for policy in [*population, *archive]:
            check_policy_fits(policy, toolbox.spec)
    except (checkpoint.CheckpointError, PolicyTaskError) as exc:
        raise _invalid(out / CHECKPOINT, exc) from None
    return population, archive, logbook


def _invalid(path: Path, exc: Exception | str) -> RunDirError:
    return RunDirError(
        f"the checkpoint {path} is not valid: {exc}; the run's other files are intact: move "
        f"the checkpoint aside and 'basil evolve --resume {path.parent}' starts the run "
        "again from generation 0"
    )


def write_checkpoint(out: Path, state: dict) -> None:
    """Write ``state`` to ``out/checkpoint.json`` atomically."""
    write_atomic(out / CHECKPOINT, checkpoint.encode(state))


# -- artefacts ------------------------------------------------------------------------


def write_artefacts(result: RunResult) -> None:
    """best.basil, archive.json, logbook.csv, archive.png, progress.png, report.md.

    Example:
        >>> import tempfile
        >>> from deap import tools
        >>> from basil_gp.language import parse
        >>> from basil_gp.toolbox import make_toolbox
        >>> logbook = tools.Logbook()
        >>> logbook.record(gen=1, best=40.0, mean=30.0, val=41.0, **{"return": 41.0})
        >>> result = RunResult(
        ...     best=parse("if s[2] > 0 then 1 else 0"), test_returns=np.array([41.0, 51.0]),
        ...     archive=make_toolbox("CartPole-v1").archive(), logbook=logbook, generations=1,
        ...     wall_time=0.1, out=Path(tempfile.mkdtemp()), config=RunConfig(env="CartPole-v1"))
        >>> write_artefacts(result)
        >>> sorted(path.name for path in result.out.iterdir())  # doctest: +NORMALIZE_WHITESPACE
        ['archive.json', 'archive.png', 'best.basil', 'logbook.csv', 'progress.png',
         'report.md']
    """
    from . import plots

    out, spec = result.out, result.config.task()
    write_atomic(out / "best.basil", unparse(result.best))
    result.archive.save(out / "archive.json")
    write_atomic(out / "logbook.csv", logbook_csv(result.logbook))
    plots.archive_heatmap(result.archive, out / "archive.png", title=f"{spec.id} archive")
    plots.progress(result.logbook, out / "progress.png", title=f"{spec.id} progress")
    write_atomic(out / "report.md", report_markdown(result))


def logbook_csv(logbook) -> str:
    """The logbook as CSV (one row per generation).

    Example:
        >>> from deap import tools
        >>> logbook = tools.Logbook()
        >>> logbook.header = ("gen", "val")
        >>> logbook.record(gen=1, val=41.5)
        >>> logbook.record(gen=2, val=60.0)
        >>> print(logbook_csv(logbook).replace("\\r", ""), end="")
        gen,val
        1,41.5
        2,60.0
    """
    buffer = io.StringIO()
    fields = list(logbook.header) if logbook.header else sorted(logbook[0]) if logbook else []
    writer = csv.DictWriter(buffer, fieldnames=fields, extrasaction="ignore")
    writer.writeheader()
    for record in logbook:
        writer.writerow(record)
    return buffer.getvalue()


def summary_lines(result: RunResult) -> list[str]:
    """The end-of-run summary the CLI prints.

    Example:
        >>> from basil_gp.language import parse
        >>> result = RunResult(
        ...     best=parse("if s[3] > 0 then 1 else 0"), test_returns=np.array([500.0, 500.0]),
        ...     archive=None, logbook=None, generations=5, wall_time=0.61,
        ...     out=Path("runs/demo"), config=RunConfig(env="CartPole-v1"))
        >>> print("\\n".join(summary_lines(result)))  # doctest: +ELLIPSIS
        best policy (1 rule, 1 predicate):
        <BLANKLINE>
            if pole_angular_velocity > 0.0 then push_right
            else push_left
        <BLANKLINE>
        test return   500.00 ± 0.00 over 2 held-out episodes (seeds 1000000+); solved ...
        search        5 generations in 0.6 s
        written to    runs/demo/
    """
    spec = result.config.task()
    best = result.best
    solved = spec.reward_threshold is not None and result.test_mean >= spec.reward_threshold
    return [
        f"best policy ({plural(best.n_rules, 'rule')}, {plural(best.complexity, 'predicate')}):",
        "",
        *("    " + line for line in unparse(best, spec, names=True).splitlines()),
        "",
        f"test return   {result.test_mean:.2f} ± {result.test_std:.2f} over "
        f"{len(result.test_returns)} held-out episodes (seeds 1000000+)"
        + (f"; solved (threshold {spec.reward_threshold:g})" if solved else ""),
        f"search        {result.generations} generations in {result.wall_time:.1f} s",
        f"written to    {result.out}/",
    ]


def _edits_line(edits: list[dict]) -> str:
    """The report's account of the advantage-guided edits.

    Example:
        >>> _edits_line([{"move": "insert", "accepted": True},
        ...              {"move": "split", "accepted": False}])
        '1 kept in 2 rounds (insert)'
        >>> _edits_line([{"move": "insert", "accepted": True, "undone": True}])
        '0 kept in 1 round; undone by the validation check'
    """
    if not edits:
        return "none"
    kept = [e["move"] for e in edits if e["accepted"] and not e.get("undone")]
    moves = f" ({', '.join(kept)})" if kept else ""
    undone = "; undone by the validation check" if any(e.get("undone") for e in edits) else ""
    return f"{len(kept)} kept in {plural(len(edits), 'round')}{moves}{undone}"


def report_markdown(result: RunResult) -> str:
    """report.md: the run's config, its results table and the best policy.

    Example:
        >>> from basil_gp.language import parse
        >>> from basil_gp.toolbox import make_toolbox
        >>> result = RunResult(
        ...     best=parse("if s[3] > 0 then 1 else 0"), test_returns=np.array([500.0, 500.0]),
        ...     archive=make_toolbox("CartPole-v1").archive(), logbook=None, generations=5,
        ...     wall_time=0.61, out=Path("runs/demo"), config=RunConfig(env="CartPole-v1"))
        >>> report = report_markdown(result)
        >>> print(report.splitlines()[0])
        # basil-gp run: CartPole-v1
        >>> "| held-out test return | 500.00 ± 0.00 (2 episodes) |" in report
        True
    """
    spec = result.config.task()
    cfg = {k: v for k, v in result.config.to_dict().items() if v not in (None, [], "")}
    rows = "\n".join(f"| `{k}` | `{v}` |" for k, v in cfg.items())
    best = result.best
    n_test = len(result.test_returns)
    return f"""# basil-gp run: {spec.id}

## Results

| | |
|---|---|
| held-out test return | {result.test_mean:.2f} ± {result.test_std:.2f} ({n_test} episodes) |
| validation return | {getattr(best, "validation", float("nan")):.2f} |
| rules / predicates | {best.n_rules} / {best.complexity} |
| generations | {result.generations} |
| advantage-guided edits | {_edits_line(result.edits)} |
| search wall time | {result.wall_time:.1f} s |
| archive | {len(result.archive)} elites, coverage {result.archive.stats().coverage:.0%} |
| reward threshold | {spec.reward_threshold} |

## Best policy

```
{unparse(best, spec, names=True)}```

Index form (`best.basil`):

```
{unparse(best)}```

## Configuration

| key | value |
|---|---|
{rows}

![archive](archive.png)
![progress](progress.png)
"""
