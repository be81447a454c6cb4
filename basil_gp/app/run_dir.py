"""A run's directory: claiming it, its ``config.json``, writing and reading its
checkpoint, and the checks that let a run resume exactly."""

from __future__ import annotations

import json
from dataclasses import fields, replace
from pathlib import Path

from ..base.errors import BasilError, ConfigError, PolicyTaskError
from ..base.files import write_atomic
from ..base.tasks import check_policy_fits
from . import checkpoint
from .checkpoint import CHECKPOINT, OLD_CHECKPOINT
from .config import RunConfig

CONFIG = "config.json"


class RunDirError(BasilError):
    """An output directory that cannot take this run, or a checkpoint that cannot be read.

    Example:
        >>> import tempfile
        >>> read_checkpoint(tempfile.mkdtemp())  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        basil_gp.app.run_dir.RunDirError: ... holds no checkpoint (checkpoint.json); ...
    """


# Settings that may change when a run resumes: they do not change its result.
RESUMABLE = ("generations", "step_budget", "workers", "dask", "checkpoint_every")


def check_out_dir(out: Path) -> None:
    """Refuse an ``--out`` that holds a run, other files, or is not a directory.

    Example:
        >>> import tempfile
        >>> folder = Path(tempfile.mkdtemp())
        >>> _ = (folder / "notes.md").write_text("mine")
        >>> check_out_dir(folder)  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        basil_gp.app.run_dir.RunDirError: ... holds files that are not a basil run (notes.md); ...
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


def claim(out: Path, config: RunConfig) -> None:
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
        basil_gp.app.run_dir.RunDirError: ... holds no basil run (no config.json); nothing to resume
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
        >>> claim(out, RunConfig(env="CartPole-v1", generations=5))
        >>> config, applied = resume_config(out, {"generations": 8, "seed": 0})
        >>> config.generations, applied
        (8, ['generations 5 -> 8'])
        >>> resume_config(out, {"population": 50})  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        basil_gp.ConfigError: population 50 conflicts with the run in ...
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


def check_same_run(config: RunConfig, stored: RunConfig, out: Path) -> None:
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
        basil_gp.app.run_dir.RunDirError: the checkpoint ... is not valid: it is not JSON (...); ...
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
