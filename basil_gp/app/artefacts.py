"""What a finished run leaves: its result, and the files written from it (the best
policy, the archive, the logbook as CSV, plots and a Markdown report)."""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..base.files import write_atomic
from ..base.text import plural
from ..language.policy import Policy
from ..language.syntax import unparse
from ..search.archive import MapElites
from .config import RunConfig


@dataclass
class RunResult:
    """What a finished run leaves: the chosen policy, its test figures and the archive.

    Example:
        >>> from basil_gp.language.syntax import parse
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
    tuning: list = field(default_factory=list)

    @property
    def test_mean(self) -> float:
        """Mean return of the best policy over the held-out test episodes."""
        return float(np.mean(self.test_returns))

    @property
    def test_std(self) -> float:
        """Standard deviation of those returns."""
        return float(np.std(self.test_returns))


def write_artefacts(result: RunResult) -> None:
    """best.basil, archive.json, logbook.csv, archive.png, progress.png, report.md.

    Example:
        >>> import tempfile
        >>> from deap import tools
        >>> from basil_gp.language.syntax import parse
        >>> from basil_gp.search.toolbox import make_toolbox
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
    plots.archive_heatmap(result.archive, path=out / "archive.png", title=f"{spec.id} archive")
    plots.progress(result.logbook, path=out / "progress.png", title=f"{spec.id} progress")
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
        >>> from basil_gp.language.syntax import parse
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
        f"search        {plural(result.generations, 'generation')}{_steps_words(result)} "
        f"in {result.wall_time:.1f} s",
        f"written to    {result.out}/",
    ]


def _steps_words(result: RunResult) -> str:
    """``, 15.4 M steps`` where the run counted the steps it took in Gymnasium's envs
    (a run on a step budget), else nothing."""
    from ..search.algorithms import steps_so_far

    steps = steps_so_far(result.logbook)
    return f", {steps / 1e6:.3g} M steps" if steps else ""


def _edits_line(edits: list[dict]) -> str:
    """The report's account of a final local search: the advantage-guided edits or the
    threshold tuning.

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


def _resolved(config: RunConfig) -> dict:
    """The run's settings, each toolbox setting left to the task (``None``) as the task's
    defaults resolve it: the λ, episodes and validation episodes the search ran with.

    Example:
        >>> _resolved(RunConfig(env="Acrobot-v1", episodes=7))["lam"]
        0.25
    """
    from ..base.settings import RUN_SETTINGS
    from ..search.toolbox import resolved_settings

    resolved = resolved_settings(config.task(), **config.toolbox_settings())
    data = config.to_dict()
    for name, value in data.items():
        setting = RUN_SETTINGS.get(name)
        exact_count = name == "max_rules" and config.rules is not None
        if value is None and setting is not None and setting.in_toolbox and not exact_count:
            data[name] = resolved.get(setting.keyword)
    return data


def report_markdown(result: RunResult) -> str:
    """report.md: the run's config, its results table and the best policy.

    Example:
        >>> from basil_gp.language.syntax import parse
        >>> from basil_gp.search.toolbox import make_toolbox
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
    cfg = {k: v for k, v in _resolved(result.config).items() if v not in (None, [], "")}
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
| generations | {result.generations}{_steps_words(result)} |
| advantage-guided edits | {_edits_line(result.edits)} |
| threshold tuning | {_edits_line(result.tuning)} |
| search wall time | {result.wall_time:.1f} s |
| archive | {len(result.archive)} elites, coverage {result.archive.stats.coverage:.0%} |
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
