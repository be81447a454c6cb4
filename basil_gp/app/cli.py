"""The ``basil`` command. Every user error is one message on stderr and exit status 2."""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from .. import __version__
from ..base.errors import BasilError, UsageError
from ..base.files import read_policy_text
from ..base.settings import RUN_SETTINGS, Setting, help_text
from ..base.text import plural

_COMMANDS: dict[str, Callable[[argparse.Namespace], int]] = {}


def command(name: str):
    """Register the handler of ``basil <name>``.

    Example:
        >>> _COMMANDS["verify"] is run_verify
        True
    """

    def register(func):
        _COMMANDS[name] = func
        return func

    return register


def load_policy(path: str, env=None):
    """Parse the policy file at ``path`` (names resolved against ``env``).

    Example:
        >>> import tempfile
        >>> path = Path(tempfile.mkdtemp()) / "p.basil"
        >>> _ = path.write_text("if s[3] > 0 then 1 elif s[3] > 1 then 0 else 0")
        >>> load_policy(str(path), "CartPole-v1").n_rules
        2
    """
    from ..language.syntax import parse

    return parse(read_policy_text(path), task=env)


# -- verify, simplify, eval, export ----------------------------------------------------


@command("verify")
def run_verify(args: argparse.Namespace) -> int:
    """``basil verify FILE [--env ENV]``: 0 when valid (lints are warnings), 1 when not.

    Example:
        >>> import tempfile
        >>> path = Path(tempfile.mkdtemp()) / "p.basil"
        >>> _ = path.write_text("if s[3] > 0 then 1 elif s[3] > 1 then 0 else 0")
        >>> main(["verify", str(path), "--env", "CartPole-v1"])
        syntax: ok
        round trip: ok
        fixed point: ok
        task CartPole-v1: ok
        rule 2: never fires: rule 1 comes first and holds wherever rule 2 does (warning)
        valid: 0 errors, 1 warning
        0
    """
    from ..base.tasks import get_task
    from ..language.verify import verify

    if args.env is not None:
        get_task(args.env)
    report = verify(read_policy_text(args.file), task=args.env)
    print(report.format())
    return 0 if report.ok else 1


@command("simplify")
def run_simplify(args: argparse.Namespace) -> int:
    """``basil simplify FILE``: the simplified canonical text (optionally pruned).

    Example:
        >>> import tempfile
        >>> path = Path(tempfile.mkdtemp()) / "p.basil"
        >>> _ = path.write_text("if s[3] > 0 then 1 elif s[3] > 1 then 0 else 0")
        >>> main(["simplify", str(path), "--env", "CartPole-v1", "--names"])
        if pole_angular_velocity > 0.0 then push_right
        else push_left
        0
    """
    from ..language.syntax import unparse
    from ..language.verify import simplify

    policy = load_policy(args.file, args.env)
    if args.prune_unused:  # first, so that the report numbers the rules as the file does
        from .explain import prune_unused

        if args.env is None:
            raise UsageError("--prune-unused runs episodes: give the task with --env ENV")
        if args.episodes < 1:
            raise UsageError(f"--episodes must be at least 1, got {args.episodes}")
        _check_seed(args.seed)
        policy, report = prune_unused(policy, args.env, episodes=args.episodes, seed=args.seed)
        print(report.format(), file=sys.stderr)
    print(unparse(simplify(policy, args.env), task=args.env, names=args.names), end="")
    return 0


@command("eval")
def run_eval(args: argparse.Namespace) -> int:
    """``basil eval FILE --env ENV``: mean, std, min, max and solved over held-out episodes.

    Example:
        >>> import tempfile
        >>> path = Path(tempfile.mkdtemp()) / "p.basil"
        >>> _ = path.write_text("if s[3] > 0 then 1 elif s[3] > 1 then 0 else 0")
        >>> main(["eval", str(path), "--env", "CartPole-v1", "--episodes", "10"])
        env       CartPole-v1
        episodes  10 (reset seeds 1000000 to 1000009)
        mean      201.500 ± 39.873 (std)
        min, max  144.0, 263.0
        solved    no (reward threshold 475.0)
        0
    """
    import numpy as np

    from ..base.tasks import get_task
    from ..engine import evaluate

    if args.episodes < 1:
        raise UsageError(f"--episodes must be at least 1, got {args.episodes}")
    _check_seed(args.seed)
    spec = get_task(args.env)
    policy = load_policy(args.file, spec)
    usage = None
    if args.usage:
        from .explain import rule_usage

        usage = rule_usage(policy, spec, episodes=args.episodes, seed=args.seed)
        returns = np.asarray(usage.returns)
    else:
        returns = evaluate([policy], spec, episodes=args.episodes, seed=args.seed)[0]
    mean = float(np.mean(returns))
    result = {
        "env": spec.id,
        "episodes": int(args.episodes),
        "seed": int(args.seed),
        "mean": mean,
        "std": float(np.std(returns)),
        "min": float(np.min(returns)),
        "max": float(np.max(returns)),
        "solved": bool(spec.reward_threshold is not None and mean >= spec.reward_threshold),
    }
    if usage is not None:
        result["usage"] = usage.to_dict()
    if args.json:
        print(json.dumps(result))
        return 0
    last = args.seed + args.episodes - 1
    print(f"env       {result['env']}")
    print(f"episodes  {result['episodes']} (reset seeds {args.seed} to {last})")
    print(f"mean      {result['mean']:.3f} ± {result['std']:.3f} (std)")
    print(f"min, max  {result['min']:.1f}, {result['max']:.1f}")
    mark = "yes" if result["solved"] else "no"
    print(f"solved    {mark} (reward threshold {spec.reward_threshold})")
    if usage is not None:
        print()
        print(usage.format())
    return 0


@command("export")
def run_export(args: argparse.Namespace) -> int:
    """``basil export FILE --format python|json|markdown``.

    Example:
        >>> import tempfile
        >>> path = Path(tempfile.mkdtemp()) / "p.basil"
        >>> _ = path.write_text("if s[3] > 0 then 1 elif s[3] > 1 then 0 else 0")
        >>> main(["export", str(path), "--format", "markdown", "--env", "CartPole-v1"])
        1. If `pole_angular_velocity > 0.0`, then **push_right**.
        2. If `pole_angular_velocity > 1.0`, then **push_left**.
        3. Otherwise, **push_left**.
        0
    """
    from ..language import export

    policy = load_policy(args.file, args.env)
    writer = {"python": export.to_python, "json": export.to_json, "markdown": export.to_markdown}
    print(writer[args.format](policy, args.env), end="")
    return 0


# -- evolve, show ----------------------------------------------------------------------


class Progress:
    """A one-line progress bar on a terminal, plain log lines otherwise, or nothing.

    The estimate of the time left starts with the second generation, so that the
    first one (a compile of the kernels after an install, say) does not skew it.

    Example:
        >>> import io
        >>> stream = io.StringIO()
        >>> progress = Progress(10, "log", stream=stream)
        >>> progress(1, {"return": 40.0, "val": 41.5}, archive=[1, 2])
        >>> stream.getvalue()  # doctest: +ELLIPSIS
        'gen 1/10  best return 40.00  val 41.50  archive 2  elapsed ...s\\n'
        >>> stream = io.StringIO()
        >>> progress = Progress(10, "log", stream=stream, budget=2_000_000)
        >>> progress(1, {"return": 40.0, "val": 41.5, "steps": 250_000}, archive=[1, 2])
        >>> stream.getvalue()  # doctest: +ELLIPSIS
        'gen 1/10  best return 40.00  val 41.50  archive 2  steps 0.25M/2M  elapsed ...s\\n'
    """

    def __init__(self, total: int, mode: str, stream=sys.stderr, budget: int = 0):
        self.total, self.mode, self.stream, self.budget = total, mode, stream, budget
        self.start = time.perf_counter()
        self.first: tuple[float, float] | None = None  # the share of the run first seen, and when
        self.last: tuple[int, str] | None = None
        self.open = False

    def __call__(self, gen: int, record: dict, archive) -> None:
        if self.mode == "quiet":
            return
        now = time.perf_counter()
        steps = record.get("steps")
        spent = ""
        if self.budget and steps is not None:
            spent = f"steps {steps / 1e6:.3g}M/{self.budget / 1e6:.3g}M  "
        line = (
            f"gen {gen}/{self.total}  best return {record['return']:.2f}  "
            f"val {record['val']:.2f}  archive {len(archive)}  {spent}"
            f"elapsed {now - self.start:.1f}s"
        )
        done = gen / max(self.total, 1)
        if self.budget and steps is not None:
            done = max(done, steps / self.budget)
        if self.first is None:
            self.first = (done, now)
        elif done > self.first[0]:
            rate = (now - self.first[1]) / (done - self.first[0])  # seconds a whole run
            line += f"  eta ≤{rate * max(1.0 - done, 0.0):.0f}s"
        self.last = (gen, line)
        if self.mode == "bar":
            self._bar(done, line)
        else:
            print(line, file=self.stream, flush=True)

    def _bar(self, done: float, line: str) -> None:
        width = 20
        filled = min(width, int(width * done))
        print(
            f"\r[{'#' * filled}{'.' * (width - filled)}] {line}\033[K",
            end="",
            file=self.stream,
            flush=True,
        )
        self.open = True

    def note(self, text: str) -> None:
        """A line of its own (not in quiet mode), e.g. that the kernels compile."""
        if self.mode != "quiet":
            print(text, file=self.stream, flush=True)

    def close(self, done: bool = False) -> None:
        """End the bar's line; ``done``: fill the bar first (a run that stopped early)."""
        if self.mode == "bar" and self.open:
            if done and self.last is not None:
                gen, line = self.last
                width = 20
                print(f"\r[{'#' * width}] {line.split('  eta')[0]}  done\033[K", end="",
                      file=self.stream)
            print(file=self.stream, flush=True)
            self.open = False


@command("evolve")
def run_evolve(args: argparse.Namespace) -> int:
    """``basil evolve ENV [...]`` or ``basil evolve --resume DIR``: one run, then a summary.

    Example:
        >>> import tempfile
        >>> out = Path(tempfile.mkdtemp()) / "run"
        >>> main(["evolve", "CartPole-v1", "--population", "10", "--generations", "2",
        ...       "--validation-episodes", "10", "--test-episodes", "10", "--out", str(out),
        ...       "--quiet"])  # doctest: +ELLIPSIS
        best policy (...):
        ...
        search        2 generations in ... s
        written to    .../run/
        0
    """
    from ..engine.parallel import WorkerError
    from .artefacts import summary_lines
    from .run import evolve

    config, out = _evolve_config(args)
    mode = "quiet" if args.quiet else ("bar" if sys.stderr.isatty() else "log")
    if mode != "quiet" and not args.resume:
        print(_settings_line(config), file=sys.stderr)
    if mode != "quiet" and (config.dask or (config.workers or 1) > 1):
        note = _parallel_note(config)
        if note:
            print(note, file=sys.stderr)
    work_map = _make_map(config.workers, config.dask, args.dask_timeout, args.dask_logs)
    progress = Progress(config.generations, mode, budget=config.step_budget or 0)
    try:
        _warm_up(config.task(), progress)
        result = evolve(config, out, resume=bool(args.resume), progress=progress, map=work_map)
    except WorkerError as exc:
        progress.close()
        print(f"basil evolve: error: {exc}; {_resume_hint(out)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        progress.close()
        print(f"basil evolve: interrupted; {_resume_hint(out)}", file=sys.stderr)
        return 130
    finally:
        close = getattr(work_map, "close", None)
        if close is not None:
            close()
    progress.close(done=True)
    print("\n".join(summary_lines(result)))
    return 0


def _settings_line(config) -> str:
    """What a run will do, in one line: the task's defaults as resolved, and which of
    them were derived from the task (one without a native kernel).

    Example:
        >>> from basil_gp.app.config import RunConfig
        >>> print(_settings_line(RunConfig(env="CartPole-v1").with_defaults()))
        ... # doctest: +NORMALIZE_WHITESPACE
        basil evolve: CartPole-v1 on its native kernel: population 200, up to 500
        generations, 1 worker; max_rules 2, lam 1.0, episodes 5
        >>> print(_settings_line(RunConfig(env="MountainCar-v0").with_defaults()))
        ... # doctest: +NORMALIZE_WHITESPACE
        basil evolve: MountainCar-v0 on its native kernel: population 200, up to 500
        generations (120 without progress), 1 worker; max_rules 3, lam 0.5, episodes 10
    """
    from ..engine.rollouts import task_kernel
    from ..search.toolbox import derived_defaults, resolved_settings

    spec = config.task()
    derived = derived_defaults(spec)
    settings = resolved_settings(spec, **config.toolbox_settings())
    keys = list(dict.fromkeys(["max_rules", "lam", "episodes", *derived]))
    shown = ", ".join(_setting_text(k, settings[k], spec, k in derived, config.lam is None)
                      for k in keys if settings.get(k) is not None)
    native = task_kernel(spec) is not None
    where = "on its native kernel" if native else "on Gymnasium's envs (derived defaults)"
    workers = plural(config.workers, "worker")
    budget = f" or {config.step_budget:,} steps" if config.step_budget else ""
    stall = f" ({config.patience} without progress)" if config.patience else ""
    return (f"basil evolve: {spec.id} {where}: population {config.population}, up to "
            f"{config.generations} generations{stall}{budget}, {workers}; {shown}")


def _setting_text(key: str, value, spec, derived: bool, default_lam: bool) -> str:
    """``key value``; a default λ derived from the task's return scale, or a documented
    one scaled with it, says so."""
    if key != "lam" or not default_lam:
        return f"{key} {value}"
    from ..base.tasks import LAM_SHARE, get_task, return_scale

    def scale(task) -> str:  # a whole number from 100 up (1,846, not 1.85e+03)
        x = return_scale(task)
        return f"{x:,.0f}" if x >= 100 else f"{x:.3g}"

    if derived:
        return f"lam {value} ({LAM_SHARE * 100:g} % of the return scale {scale(spec)})"
    documented = spec.profile.defaults["lam"] if spec.profile else value
    if value == documented:
        return f"lam {value}"
    return (f"lam {value} ({spec.id}'s documented {documented} scaled by the return scale, "
            f"{scale(get_task(spec.id))} as registered, {scale(spec)} here)")


def _parallel_note(config) -> str | None:
    """A warning where worker processes cannot pay off: a task on a native kernel
    evaluates a generation in milliseconds, less than a round trip to the workers.

    Example:
        >>> from basil_gp.app.config import RunConfig
        >>> print(_parallel_note(RunConfig(env="CartPole-v1", workers=2)))  # doctest: +ELLIPSIS
        basil evolve: note: CartPole-v1 runs on a compiled kernel...
    """
    from ..engine.rollouts import task_kernel

    if task_kernel(config.task()) is None:
        return None
    return (
        f"basil evolve: note: {config.task().id} runs on a compiled kernel, a generation in "
        "milliseconds, which a round trip to worker processes or a Dask cluster can cost "
        "more than it saves (python bench/scaling.py measures it); workers pay off on "
        "tasks that run on Gymnasium's envs"
    )


def _warm_up(env, progress: Progress, after: float = 1.0) -> None:
    """Load the compiled kernels, saying so when that takes a while (a compile: once
    after an install)."""
    import threading

    from ..engine.rollouts import warm_up

    timer = threading.Timer(
        after,
        progress.note,
        ["basil evolve: compiling the engine's kernels (once after an install, ~5 s) ..."],
    )
    timer.daemon = True
    timer.start()
    try:
        warm_up(env)
    finally:
        timer.cancel()


def _resume_hint(out: Path) -> str:
    from .run_dir import CONFIG

    if (out / CONFIG).exists():
        return f"resume with 'basil evolve --resume {out}'"
    return "nothing was written"


def _evolve_config(args: argparse.Namespace):
    """The run's config and directory, from flags and TOML, or from the run resumed."""
    from ..base.tasks import get_task
    from .config import RunConfig, load_toml
    from .run import default_out_dir
    from .run_dir import check_out_dir, resume_config

    settings = load_toml(args.config) if args.config else {}
    settings.update({s.name: getattr(args, s.name) for s in _evolve_flags()
                     if getattr(args, s.name) is not None})
    settings.update({k: v for k, v in _task_settings(args).items() if k != "env"})
    env = settings.pop("env", None)
    if env is not None and not isinstance(env, str):
        raise UsageError(f"env must be a task id such as 'CartPole-v1', got {env!r}")
    if args.env is not None:
        if env is not None and env != args.env and env != get_task(args.env).id:
            raise UsageError(f"the task {args.env} differs from the config file's env {env!r}")
        env = args.env
    if args.resume:
        if args.out:
            raise UsageError("give either --resume DIR or --out DIR, not both")
        out = Path(args.resume)
        if env is not None:
            settings["env"] = get_task(env).id
        config, applied = resume_config(out, settings)
        if applied:
            print(f"basil evolve: resuming {out} with {', '.join(applied)}", file=sys.stderr)
        return config, out
    if env is None:
        raise UsageError(
            "give a task id (e.g. 'basil evolve CartPole-v1', or env = ... in --config) "
            "or --resume DIR"
        )
    config = RunConfig(env=env, **settings)
    config.check()
    config.env = config.task().id
    config = config.with_defaults()
    config.check()
    out = Path(args.out) if args.out else default_out_dir(config.env)
    check_out_dir(out)
    for path in config.init:
        read_policy_text(path)  # fail early on a missing seed file
    return config, out


def _make_map(workers: int | None, dask: str | None, timeout: float = 30.0,
              logs: bool = False):
    if (workers is None or workers <= 1) and not dask:
        return None
    if not timeout > 0 or timeout == float("inf"):
        raise UsageError(f"--dask-timeout must be a number of seconds > 0, got {timeout}")
    try:
        from ..engine.parallel import make_map
    except ImportError as exc:  # pragma: no cover
        raise UsageError(f"parallel evaluation is unavailable: {exc}") from None
    if dask and not logs:
        _quiet_dask_logs()
    return make_map(workers=workers, dask=dask, timeout=timeout)


def _quiet_dask_logs() -> None:
    """``distributed``'s own logs (tracebacks of a lost connection) off: basil says what
    went wrong in one message; ``--dask-logs`` keeps them."""
    import logging

    import dask
    import distributed  # noqa: F401  (its import configures its loggers: quiet them after)

    dask.config.set({"distributed.logging.distributed": "critical"})
    prefixes = ("distributed", "asyncio", "tornado")
    names = [n for n in logging.root.manager.loggerDict if n.startswith(prefixes)]
    for name in (*prefixes, *names):  # child loggers given levels of their own too
        logging.getLogger(name).setLevel(logging.CRITICAL + 1)


@command("show")
def run_show(args: argparse.Namespace) -> int:
    """``basil show DIR [--top N]``: a run's archive as a table, best first.

    Example:
        >>> import tempfile
        >>> out = Path(tempfile.mkdtemp()) / "run"
        >>> _ = main(["evolve", "CartPole-v1", "--population", "10", "--generations", "1",
        ...           "--validation-episodes", "10", "--test-episodes", "10", "--out", str(out),
        ...           "--quiet"])  # doctest: +ELLIPSIS
        best policy ...
        >>> main(["show", str(out), "--top", "1"])  # doctest: +ELLIPSIS
        cell       rules preds    fitness       test  policy
        ... if ... else ...
        0
    """
    if args.top is not None and args.top < 0:
        raise UsageError(f"--top must be at least 0, got {args.top}")
    path = Path(args.dir) / "archive.json"
    if not path.is_file():
        raise UsageError(
            f"{args.dir} holds no archive.json (is it a 'basil evolve' run directory?)"
        )
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        rows = sorted((_show_row(e) for e in data["elites"]), key=lambda row: -row[0])
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
        raise UsageError(f"{path} is not a basil-gp archive: {type(exc).__name__}: {exc}") from None
    if args.top is not None:
        rows = rows[: args.top]
    print(f"{'cell':<10} {'rules':>5} {'preds':>5} {'fitness':>10} {'test':>10}  policy")
    for row in rows:
        print(row[1])
    return 0


def _show_row(elite: dict) -> tuple[float, str]:
    """An elite's fitness and its line in ``basil show``; TypeError for odd fields."""
    fitness, text = elite["fitness"], elite["text"]
    if not isinstance(text, str) or isinstance(fitness, bool):
        raise TypeError(f"an elite's text must be a string, got {text!r:.40}")
    fitness = float(fitness)
    test = (elite.get("test") or {}).get("mean")
    test_text = f"{float(test):10.2f}" if test is not None else f"{'-':>10}"
    one_line = " ".join(text.split())
    cell = ",".join(str(int(c)) for c in elite["cell"])
    line = (
        f"{cell:<10} {int(elite['rules']):>5} {int(elite['complexity']):>5} {fitness:>10.2f} "
        f"{test_text}  {one_line}"
    )
    return fitness, line


# -- explain, render --------------------------------------------------------------------


def _check_steps(steps: int | None) -> None:
    if steps is not None and steps < 0:
        raise UsageError(f"--steps must be at least 0, got {steps}")


def _check_seed(seed: int) -> None:
    """Gymnasium's reset seeds are whole numbers >= 0."""
    if seed < 0:
        raise UsageError(f"--seed must be at least 0, got {seed}")


@command("explain")
def run_explain(args: argparse.Namespace) -> int:
    """``basil explain FILE --env ENV``: one episode, step by step.

    Example:
        >>> import tempfile
        >>> path = Path(tempfile.mkdtemp()) / "p.basil"
        >>> _ = path.write_text("if s[3] > 0 then 1 elif s[3] > 1 then 0 else 0")
        >>> main(["explain", str(path), "--env", "CartPole-v1", "--steps", "2"])
        ... # doctest: +ELLIPSIS
        step 0: cart_position=+0.0137 ... else -> push_left  reward 1.0
        step 1: ... rule 1: pole_angular_velocity > 0.0 -> push_right  reward 2.0
        stopped after 2 steps (the cap); return 2.0
        0
    """
    from ..base.tasks import get_task
    from .explain import trace

    _check_steps(args.steps)
    _check_seed(args.seed)
    spec = get_task(args.env)
    policy = load_policy(args.file, spec)
    result = trace(policy, spec, seed=args.seed, steps=args.steps)
    if args.json:
        print(json.dumps(result.to_dict()))
    else:
        print(result.format(spec))
    return 0


@command("render")
def run_render(args: argparse.Namespace) -> int:
    """``basil render FILE --env ENV --out X.gif``: an animated GIF of one episode.

    Example:
        >>> import tempfile
        >>> path = Path(tempfile.mkdtemp()) / "p.basil"
        >>> _ = path.write_text("if s[3] > 0 then 1 elif s[3] > 1 then 0 else 0")
        >>> gif = path.with_suffix(".gif")
        >>> main(["render", str(path), "--env", "CartPole-v1", "--steps", "2", "--out", str(gif)])
        ... # doctest: +ELLIPSIS
        wrote .../p.gif: 3 frames, 2 steps, return 2
        0
    """
    from ..base.tasks import get_task
    from .render import render_gif

    _check_steps(args.steps)
    _check_seed(args.seed)
    if args.fps <= 0:
        raise UsageError(f"--fps must be positive, got {args.fps}")
    _check_gif_path(Path(args.out))
    spec = get_task(args.env)
    policy = load_policy(args.file, spec)
    try:
        result = render_gif(policy, spec, args.out, seed=args.seed, steps=args.steps, fps=args.fps)
    except OSError as exc:
        raise UsageError(f"cannot write {args.out}: {exc.strerror or exc}") from None
    print(
        f"wrote {args.out}: {len(result.steps) + 1} frames, "
        f"{len(result.steps)} steps, return {result.episode_return:g}"
    )
    return 0


def _check_gif_path(path: Path) -> None:
    """Refuse an ``--out`` that cannot take the GIF, before the episode runs."""
    if path.is_dir():
        raise UsageError(f"--out {path} is a directory; give a file such as {path / 'x.gif'}")
    for parent in path.parents:
        if parent.exists():
            if not parent.is_dir():
                raise UsageError(f"--out {path}: {parent} is not a directory")
            break


# -- the parser ------------------------------------------------------------------------

# The run settings that shape a task beyond its id: every command that takes a task
# takes their flags (read as JSON and comma-separated names by _task_settings).
TASK_OPTIONS = ("env_kwargs", "variables", "actions")


def _help(setting: Setting) -> str:
    """The setting's help from the run schema, its default and task values included (as
    argparse reads it: ``%`` doubled)."""
    return help_text(setting).replace("%", "%%")


def _add_task_options(p: argparse.ArgumentParser) -> None:
    """The flags that shape a task beyond its id: ``gymnasium.make`` keyword arguments
    and the names a policy may use."""
    for name in TASK_OPTIONS:
        setting = RUN_SETTINGS[name]
        p.add_argument(setting.flag, dest=name, metavar=setting.metavar, help=_help(setting))


def _evolve_flags() -> list[Setting]:
    """The run settings ``basil evolve`` has a flag of its own for (all but the task,
    its positional ``ENV`` and the task options)."""
    return [s for s in RUN_SETTINGS.values() if s.name != "env" and s.name not in TASK_OPTIONS]


def _add_evolve_flags(p: argparse.ArgumentParser) -> None:
    """One flag per run setting, its help from the run schema (``--episodes N``: search
    episodes per policy and generation, the default 5 and each task's own)."""
    for setting in _evolve_flags():
        options: dict[str, Any] = {"dest": setting.name, "help": _help(setting)}
        if setting.kind == "choice":
            options["choices"] = setting.choices
        else:
            options["metavar"] = setting.metavar or None
        if setting.kind in ("int", "float"):
            options["type"] = int if setting.kind == "int" else float
        elif setting.kind == "texts":
            options["nargs"] = "+"
        p.add_argument(setting.flag, **options)


def _task_settings(args: argparse.Namespace) -> dict:
    """The task flags given, as :class:`~basil_gp.app.config.RunConfig` settings."""
    settings = {}
    if getattr(args, "env", None) is not None:
        settings["env"] = args.env
    if getattr(args, "env_kwargs", None) is not None:
        try:
            kwargs = json.loads(args.env_kwargs)
        except json.JSONDecodeError as exc:
            raise UsageError(
                f"--env-kwargs is not valid JSON ({exc.msg} at column {exc.colno}); "
                "give an object such as '{\"enable_wind\": true}'"
            ) from None
        if not isinstance(kwargs, dict):
            raise UsageError(
                f"--env-kwargs must be a JSON object such as '{{\"enable_wind\": true}}', "
                f"got {args.env_kwargs}"
            )
        settings["env_kwargs"] = kwargs
    for key in ("variables", "actions"):
        value = getattr(args, key, None)
        if value is not None:
            settings[key] = [name.strip() for name in value.split(",")]
    return settings


def _resolve_task(args: argparse.Namespace) -> None:
    """Replace ``args.env`` by the task's spec, built with the task flags."""
    from .config import RunConfig

    settings = _task_settings(args)
    if settings and "env" not in settings:
        flags = ", ".join(f"--{k.replace('_', '-')}" for k in settings)
        raise UsageError(f"{flags} shape a task: give it with --env ENV")
    if "env" in settings:
        config = RunConfig(**settings)
        config.check()
        args.env = config.task()


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``basil`` command.

    Example:
        >>> args = build_parser().parse_args(["eval", "p.basil", "--env", "CartPole-v1"])
        >>> args.command, args.episodes, args.seed
        ('eval', 1000, 1000000)
    """
    parser = argparse.ArgumentParser(
        prog="basil", description="Evolve, check and run compact rule-list policies (BASIL)."
    )
    parser.add_argument("--version", action="version", version=f"basil-gp {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    p = sub.add_parser("evolve", help="evolve a policy for a Gymnasium task")
    p.add_argument("env", nargs="?", metavar="ENV", help=RUN_SETTINGS["env"].help)
    _add_task_options(p)
    _add_evolve_flags(p)
    p.add_argument(
        "--dask-timeout",
        dest="dask_timeout",
        type=float,
        default=30.0,
        metavar="S",
        help="seconds to wait for the scheduler, or for a worker while none is left (default 30)",
    )
    p.add_argument(
        "--dask-logs", dest="dask_logs", action="store_true", help="show distributed's own logs"
    )
    p.add_argument("--config", metavar="FILE.toml", help="settings file (flags override it)")
    p.add_argument("--out", metavar="DIR", help="run directory (runs/<env>-<timestamp>)")
    p.add_argument("--resume", metavar="DIR", help="continue the run in DIR")
    p.add_argument("--quiet", action="store_true", help="no progress output")

    p = sub.add_parser("eval", help="evaluate a policy on held-out episodes")
    p.add_argument("file")
    p.add_argument("--env", required=True, help="Gymnasium task id, e.g. CartPole-v1")
    _add_task_options(p)
    p.add_argument("--episodes", type=int, default=1000, help="number of episodes (1000)")
    p.add_argument("--seed", type=int, default=1_000_000, help="seed of episode 0 (1000000)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--usage", action="store_true", help="also count how often each rule fires")

    p = sub.add_parser("verify", help="check a policy file: round trip, task fit, lints")
    p.add_argument("file", help="policy file in the basil-gp language")
    p.add_argument("--env", help="Gymnasium task id: allows names and checks the policy fits")
    _add_task_options(p)

    p = sub.add_parser("simplify", help="print the simplified canonical text of a policy")
    p.add_argument("file")
    p.add_argument("--env", help="Gymnasium task id (for names)")
    _add_task_options(p)
    p.add_argument("--names", action="store_true", help="print variables and actions by name")
    p.add_argument(
        "--prune-unused",
        dest="prune_unused",
        action="store_true",
        help="also drop rules that never fire in --episodes episodes (needs --env)",
    )
    p.add_argument("--episodes", type=int, default=1000, help="episodes for --prune-unused (1000)")
    p.add_argument("--seed", type=int, default=1_000_000, help="seed of episode 0 (1000000)")

    p = sub.add_parser("export", help="export a policy as Python, JSON or Markdown")
    p.add_argument("file")
    p.add_argument("--format", choices=("python", "json", "markdown"), default="python")
    p.add_argument("--env", help="Gymnasium task id (for names)")
    _add_task_options(p)

    p = sub.add_parser("explain", help="trace one episode: state, rule fired, action, reward")
    p.add_argument("file")
    p.add_argument("--env", required=True, help="Gymnasium task id, e.g. CartPole-v1")
    _add_task_options(p)
    p.add_argument("--seed", type=int, default=0, help="seed of reset (0)")
    p.add_argument("--steps", type=int, help="stop after N steps (the whole episode)")
    p.add_argument("--json", action="store_true", help="print one JSON object")

    p = sub.add_parser("render", help="an animated GIF of one episode, the firing rule lit")
    p.add_argument("file")
    p.add_argument("--env", required=True, help="Gymnasium task id, e.g. CartPole-v1")
    _add_task_options(p)
    p.add_argument("--out", default="episode.gif", help="GIF to write (episode.gif)")
    p.add_argument("--seed", type=int, default=0, help="seed of reset (0)")
    p.add_argument("--steps", type=int, help="stop after N steps (the whole episode)")
    p.add_argument("--fps", type=int, default=30, help="frames per second (30)")

    p = sub.add_parser("show", help="the archive of a run, best first")
    p.add_argument("dir", help="a run directory written by 'basil evolve'")
    p.add_argument("--top", type=int, help="show only the N best")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``basil`` console script; returns the exit status.

    Every user error is one message on stderr and status 2.

    Example:
        >>> main(["verify", "no-such-file.basil"])
        2
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help(sys.stderr)
        return 2
    if "" not in sys.path and os.getcwd() not in sys.path:
        # as 'python -m' does: a task's module (my_envs:MyCar-v0) imports from here
        sys.path.insert(0, os.getcwd())
    try:
        if args.command not in ("evolve", "show"):
            _resolve_task(args)
        return _COMMANDS[args.command](args)
    except BasilError as exc:
        print(f"basil {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"basil {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
