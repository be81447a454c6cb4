"""BASIL on CartPole-v1, MountainCar-v0 and Acrobot-v1 with the defaults of
``basil evolve ENV --seed S``, 5 seeds each, on one core.

Prints per task: the median search wall time, generations, the best policy's rules and
predicates, and its mean ± std over 1,000 held-out test episodes (seeds 1,000,000 + i).

    python bench/evolve.py [--seeds 5] [--tasks CartPole-v1 ...]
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

from basil_gp import unparse  # noqa: E402
from basil_gp.config import RunConfig  # noqa: E402
from basil_gp.runner import evolve  # noqa: E402

TASKS = ("CartPole-v1", "MountainCar-v0", "Acrobot-v1")


def run_task(task: str, seeds: int) -> list:
    results = []
    for seed in range(seeds):
        with tempfile.TemporaryDirectory() as tmp:
            result = evolve(RunConfig(env=task, seed=seed), Path(tmp) / "run")
        results.append(result)
        print(
            f"  {task} seed {seed}: test {result.test_mean:8.2f} ± {result.test_std:6.2f}  "
            f"rules {result.best.n_rules} predicates {result.best.complexity}  "
            f"gens {result.generations:3d}  search {result.wall_time:6.2f} s",
            flush=True,
        )
    return results


def median_row(task: str, results: list) -> str:
    ranked = sorted(results, key=lambda r: r.test_mean)
    mid = ranked[len(ranked) // 2]
    return (
        f"| {task} | {mid.test_mean:.2f} ± {mid.test_std:.2f} | {mid.best.n_rules} | "
        f"{mid.best.complexity} | {statistics.median(r.generations for r in results):.0f} | "
        f"{statistics.median(r.wall_time for r in results):.2f} s |"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--tasks", nargs="+", default=list(TASKS))
    args = parser.parse_args()
    print(f"command: {machine.command()}")
    print(f"machine: {machine.describe()}")
    rows = []
    for task in args.tasks:
        results = run_task(task, args.seeds)
        rows.append(median_row(task, results))
        mid = sorted(results, key=lambda r: r.test_mean)[len(results) // 2]
        print(f"  median-seed policy for {task}:")
        print("    " + unparse(mid.best, task, names=True).replace("\n", "\n    ").rstrip())
    print()
    print("| task | held-out test mean ± std (median seed) | rules | predicates | "
          "generations (median) | search wall time (median) |")
    print("|---|---|---|---|---|---|")
    print("\n".join(rows))


if __name__ == "__main__":
    main()
