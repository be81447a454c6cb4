"""A task from scratch with basil-gp's defaults, as a user runs it, seed by seed.

Not a test. Runs ``basil evolve TASK --seed S --out DIR`` (the installed command, its
defaults, no ``--init``) for each seed, one after the other, and prints each seed's
held-out test mean ± std over 1,000 episodes (reset seeds 1,000,000 + i), rules,
predicates, generations and wall time (the whole command: search, final choice and
tests), then the median and the worst seed, and the median seed's policy.

    python bench/from_scratch.py                          # LunarLander-v3, seeds 0-2
    python bench/from_scratch.py --seeds 5                # seeds 0-4 (the README)
    python bench/from_scratch.py --task my_envs:MyCar-v0 --seeds 5 -- --variables x,v
    python bench/from_scratch.py --first 3 --seeds 2       # seeds 3 and 4
    python bench/from_scratch.py --keep runs               # runs/seed0 ... kept
"""

from __future__ import annotations

import argparse
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import machine  # noqa: E402

TEST = re.compile(r"test return\s+(-?[\d.]+) ± ([\d.]+) over (\d+)")
SIZE = re.compile(r"best policy \((\d+) rules?, (\d+) predicates?\)")
GENS = re.compile(r"search\s+(\d+) generations")


def run(task: str, seed: int, extra: list[str], out: Path) -> dict:
    command = ["basil", "evolve", task, "--seed", str(seed), "--out", str(out), *extra]
    started = time.perf_counter()
    done = subprocess.run(command, capture_output=True, text=True)
    wall = time.perf_counter() - started
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(command)} failed ({done.returncode}):\n{done.stderr}")
    text = done.stdout
    mean, std, episodes = TEST.search(text).groups()
    rules, predicates = SIZE.search(text).groups()
    return dict(seed=seed, mean=float(mean), std=float(std), episodes=int(episodes),
                rules=int(rules), predicates=int(predicates),
                generations=int(GENS.search(text).group(1)), wall=wall,
                policy=(out / "best.basil").read_text(encoding="utf-8"),
                settings=done.stderr.splitlines()[0] if done.stderr else "")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="LunarLander-v3")
    parser.add_argument("--seeds", type=int, default=3, help="how many seeds (3)")
    parser.add_argument("--first", type=int, default=0, help="the first seed (0)")
    parser.add_argument("--keep", type=Path, default=None,
                        help="keep each seed's run directory (logbook, archive, report) "
                             "under this folder, not in a temporary one")
    parser.add_argument("extra", nargs="*", help="more flags for basil evolve, after --")
    args = parser.parse_args(argv)
    print(f"command: {machine.command()}")
    print(f"machine: {machine.describe()}")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        runs = args.keep or Path(tmp)
        for seed in range(args.first, args.first + args.seeds):
            row = run(args.task, seed, args.extra, runs / f"seed{seed}")
            if not rows:
                print(row["settings"])
                print("| seed | held-out test (1,000 episodes) | rules | predicates "
                      "| generations | wall |")
                print("|---|---|---|---|---|---|")
            rows.append(row)
            print(f"| {seed} | {row['mean']:.2f} ± {row['std']:.2f} | {row['rules']} | "
                  f"{row['predicates']} | {row['generations']} | {row['wall']:.0f} s |",
                  flush=True)
    means = [r["mean"] for r in rows]
    median = sorted(rows, key=lambda r: r["mean"])[len(rows) // 2]
    worst = min(rows, key=lambda r: r["mean"])
    print(f"median {statistics.median(means):.2f} (seed {median['seed']}), worst "
          f"{worst['mean']:.2f} (seed {worst['seed']}), wall median "
          f"{statistics.median(r['wall'] for r in rows):.0f} s")
    print(f"\nthe median seed's policy:\n\n{median['policy']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
