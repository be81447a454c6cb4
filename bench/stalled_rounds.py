"""How rounds of policy iteration end from where a run stopped.

Not a test. Restores a ``basil evolve`` run directory's last checkpoint (its archive, its
validation means), takes the start a round of the next generation would take (the best
by validation of the four fittest elites) and runs ``--rounds`` rounds from it, on the
episodes of the generations after the run's last (``bg.surrogate.iterate``, as the
toolbox calls it). Each line: the round's generation; whether it accepted a policy, and
then that policy's validation mean, beside the start's; the finalists its race ended
with, each with its paired gain in fitness over the start ± its standard error and the
episodes it ran; and the steps the round took. A round whose finalists all lose tells of
proposals that do not gain; one whose finalists are ahead but unconfirmed after 1,500
episodes, of gains below what the race can tell.

    python bench/stalled_rounds.py runs/seed2 --rounds 3
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import machine  # noqa: E402

import basil_gp.search.edits as edits  # noqa: E402
from basil_gp.app.run_dir import load_run, restore_checkpoint  # noqa: E402
from basil_gp.engine.parallel import CHUNKS_PER_WORKER, ProcessPoolMap, chunk_size_for  # noqa: E402
from basil_gp.search import algorithms  # noqa: E402
from basil_gp.search.surrogate import iterate  # noqa: E402
from basil_gp.search.toolbox import ITERATE_KEY, make_toolbox  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", help="a basil evolve run directory")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    stored, state = load_run(args.run)
    if state is None:
        sys.exit(f"{args.run} has no checkpoint yet")
    spec = stored.task()
    config = stored.with_defaults(spec)
    races: list[tuple] = []
    race = edits._race

    def recorded_race(pool, seeds, toolbox, significance, **kwargs):
        pick, bound, returns = race(pool, seeds, toolbox, significance, **kwargs)
        races.append(list(finalists))
        return pick, bound, returns

    def paired(pool, returns, lam):  # the finalists as the race leaves them
        mean, se = paired_gain(pool, returns, lam)
        finalists[:] = [(float(m), float(s), returns.shape[1]) for m, s in zip(mean, se)]
        return mean, se

    finalists: list[tuple] = []
    paired_gain = edits._paired_gain
    edits._race, edits._paired_gain = recorded_race, paired
    print(f"command: {machine.command()}")
    print(f"machine: {machine.describe()}")
    with ProcessPoolMap(args.workers) as pool:
        toolbox = make_toolbox(
            spec, seed=config.seed, map=pool, jobs=args.workers * CHUNKS_PER_WORKER,
            chunk_size=chunk_size_for(config.population, args.workers),
            **config.toolbox_settings())
        _, archive, logbook = restore_checkpoint(state, toolbox, Path(args.run))
        lam = toolbox.evaluator.lam
        start = algorithms._best_validated(toolbox, archive.top(algorithms.ITERATE_FROM), lam)
        last = logbook[-1]["gen"]
        validation = float(toolbox.validate([start])[0])
        print(f"{spec.id} seed {config.seed}, after generation {last}: the start validates "
              f"at {validation:.2f} ({len(start)} rules, {start.complexity} predicates)\n")
        print("| generation | accepted (its validation) | finalists: paired gain ± se (episodes) "
              "| steps |")
        print("|---|---|---|---|")
        for gen in range(last + 1, last + 1 + args.rounds):
            taken = toolbox.steps_taken()
            better, record = iterate(start, toolbox, key=ITERATE_KEY + gen)
            steps = toolbox.steps_taken() - taken
            accepted = (f"{float(toolbox.validate([better])[0]):.2f}" if record["accepted"]
                        else "no")
            ends = "; ".join(f"{m:+.2f} ± {s:.2f} ({e})" for m, s, e in (races or [[]])[-1])
            print(f"| {gen} | {accepted} | {ends or '–'} | {steps / 1e6:.2f} M |", flush=True)


if __name__ == "__main__":
    main()
