"""BASIL on CartPole-v1, MountainCar-v0 and Acrobot-v1 with the defaults of
``basil evolve ENV --seed S``, 5 seeds each (``--seeds N``: 0 .. N − 1), on one core.

Prints every seed's figures as it ends and a line per task with the median and the worst
seed, then a table: per task the median search wall time, generations, the best policy's
rules and predicates, its mean ± std over 1,000 held-out test episodes (seeds
1,000,000 + i), and the worst seed beside the median.

    python bench/evolve.py [--seeds 5] [--tasks CartPole-v1 ...] [--set KEY=VALUE ...]

``--set`` changes a ``RunConfig`` setting for every run (``--set improve=0``: the genetic
algorithm alone); several go after one ``--set`` or after one each.

:func:`run_seed` is the one place the benchmarks run ``basil evolve ENV --seed S``;
``bench/paper_table.py`` uses it for its BASIL rows.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parent))

import machine  # noqa: E402
from report import median_run  # noqa: E402

from basil_gp import unparse  # noqa: E402
from basil_gp.app.config import RunConfig  # noqa: E402
from basil_gp.app.run import evolve  # noqa: E402
from basil_gp.engine import starts  # noqa: E402

TASKS = ("CartPole-v1", "MountainCar-v0", "Acrobot-v1")


def run_seed(task: str, seed: int, **settings) -> dict:
    """``basil evolve TASK --seed SEED`` (plus any RunConfig ``settings``), as plain data:
    the best policy's held-out test mean and std, rules, predicates, text, generations,
    search wall time and search CPU time (the generations, the final choice, its edits
    and its threshold tuning), and the tuning rounds kept."""
    # as a fresh `basil evolve` starts, with no start states made yet: the first
    # validation's 1,000 Gymnasium resets are this seed's own, not an earlier seed's
    starts.forget()
    with tempfile.TemporaryDirectory() as tmp:
        config = RunConfig(env=task, seed=seed, **settings)
        result = evolve(config, Path(tmp) / "run")
    return {
        "seed": seed,
        "test_mean": result.test_mean,
        "test_std": result.test_std,
        "test_episodes": len(result.test_returns),
        "rules": result.best.n_rules,
        "predicates": result.best.complexity,
        "generations": result.generations,
        "wall_time": result.wall_time,
        "cpu_time": result.cpu_time,
        "policy": unparse(result.best, task, names=True),
        "tuned": sum(r["accepted"] and not r.get("undone") for r in result.tuning),
    }


def run_task(task: str, seeds: int, **settings) -> list[dict]:
    """:func:`run_seed` for seeds 0 .. ``seeds`` − 1, one progress line each."""
    runs = []
    for seed in range(seeds):
        run = run_seed(task, seed, **settings)
        runs.append(run)
        print(
            f"  {task} seed {seed}: test {run['test_mean']:8.2f} ± {run['test_std']:6.2f}  "
            f"rules {run['rules']} predicates {run['predicates']}  "
            f"gens {run['generations']:3d}  search {run['wall_time']:6.2f} s",
            flush=True,
        )
    mid, worst = median_run(runs), min(runs, key=lambda r: r["test_mean"])
    print(
        f"  {task}: median {mid['test_mean']:.2f} (seed {mid['seed']}), worst "
        f"{worst['test_mean']:.2f} (seed {worst['seed']}), at most "
        f"{max(r['rules'] for r in runs)} rules and {max(r['predicates'] for r in runs)} "
        f"predicates, search {statistics.median(r['wall_time'] for r in runs):.2f} s "
        f"(median; {statistics.median(r['cpu_time'] for r in runs):.2f} s CPU)",
        flush=True,
    )
    return runs


def median_row(task: str, runs: list[dict]) -> str:
    mid = median_run(runs)
    worst = min(runs, key=lambda r: r["test_mean"])
    return (
        f"| {task} | {mid['test_mean']:.2f} ± {mid['test_std']:.2f} | "
        f"{worst['test_mean']:.2f} (seed {worst['seed']}, {worst['rules']} rules, "
        f"{worst['predicates']} predicates) | {mid['rules']} | "
        f"{mid['predicates']} | {statistics.median(r['generations'] for r in runs):.0f} | "
        f"{statistics.median(r['wall_time'] for r in runs):.2f} s |"
    )


def _setting(item: str) -> tuple[str, object]:
    key, sep, value = item.partition("=")
    if not sep or key not in RunConfig.__dataclass_fields__:
        raise SystemExit(f"--set takes KEY=VALUE with a RunConfig key, got {item!r}")
    for kind in (int, float):
        try:
            return key, kind(value)
        except ValueError:
            pass
    return key, value


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--tasks", nargs="+", default=list(TASKS))
    parser.add_argument("--set", nargs="+", action="extend", default=[], metavar="KEY=VALUE",
                        help="RunConfig settings for every run, e.g. improve=0")
    args = parser.parse_args()
    settings = dict(_setting(item) for item in args.set)
    print(f"command: {machine.command()}")
    print(f"machine: {machine.describe()}")
    rows = []
    for task in args.tasks:
        runs = run_task(task, args.seeds, **settings)
        rows.append(median_row(task, runs))
        print(f"  median-seed policy for {task}:")
        print("    " + median_run(runs)["policy"].replace("\n", "\n    ").rstrip())
    print()
    print("| task | held-out test mean ± std (median seed) | worst seed | rules | predicates | "
          "generations (median) | search wall time (median) |")
    print("|---|---|---|---|---|---|---|")
    print("\n".join(rows))


if __name__ == "__main__":
    main()
