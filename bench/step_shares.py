"""Where a run's environment steps go, phase by phase.

Not a test. Runs ``basil_gp.app.run.evolve`` on a task with its defaults (in one
process, 10 test episodes) for a few generations, with the toolbox's phases wrapped to count the
steps taken in Gymnasium's envs and the wall time of each: the generations' evaluations
(``evaluate_population``), the validations (``validate``, the final choice's included)
and the rounds of policy iteration (``iterate``), split into their branch values
(``branch_values``) and their races (``_race``; on a task whose final choice makes
advantage-guided edits, as the native tasks' does, their races are counted there too).

    python bench/step_shares.py                   # LunarLander-v3, seed 0, 16 generations
    python bench/step_shares.py --seed 3 --generations 8
"""

from __future__ import annotations

import argparse
import collections
import functools
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import machine  # noqa: E402

import basil_gp.engine as engine  # noqa: E402
import basil_gp.search.edits as edits  # noqa: E402
from basil_gp.app import run  # noqa: E402
from basil_gp.app.config import RunConfig  # noqa: E402

PHASES = ("evaluate_population", "validate", "iterate")
PARTS = ((engine, "branch_values"), (edits, "_race"))  # called within iterate


def counted(fn, name: str, totals: dict, steps):
    """``fn``, adding its steps (``steps()`` before and after) and seconds to ``totals``."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        taken, started = steps(), time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            totals[name][0] += steps() - taken
            totals[name][1] += time.perf_counter() - started

    return wrapper


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="LunarLander-v3")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--generations", type=int, default=16)
    args = parser.parse_args()
    totals: dict = collections.defaultdict(lambda: [0, 0.0])
    toolboxes = []
    make_toolbox = run.make_toolbox

    def counting_toolbox(*a, **k):
        toolbox = make_toolbox(*a, **k)
        for name in PHASES:
            setattr(toolbox, name, counted(getattr(toolbox, name), name, totals,
                                           toolbox.steps_taken))
        toolboxes.append(toolbox)
        return toolbox

    def steps() -> int:
        return toolboxes[-1].steps_taken()

    run.make_toolbox = counting_toolbox
    for module, name in PARTS:
        setattr(module, name, counted(getattr(module, name), name, totals, steps))
    config = RunConfig(env=args.task, seed=args.seed, generations=args.generations,
                       workers=1, test_episodes=10)
    started = time.perf_counter()
    result = run.evolve(config, Path(tempfile.mkdtemp()) / "run")
    elapsed = time.perf_counter() - started
    everything = steps()
    print(f"command: {machine.command()}")
    print(f"machine: {machine.describe()}")
    print(f"{args.task} seed {args.seed}: {result.generations} generations, "
          f"{everything / 1e6:.2f} M steps, {elapsed:.0f} s (the final choice and tests "
          "included)\n")
    print("| phase | steps | share | seconds |")
    print("|---|---|---|---|")
    for name in (*PHASES, *(name for _, name in PARTS)):
        taken, seconds = totals[name]
        label = f"… {name}" if name not in PHASES else name
        print(f"| {label} | {taken / 1e6:.2f} M | {100 * taken / max(everything, 1):.0f} % "
              f"| {seconds:.0f} |")


if __name__ == "__main__":
    main()
