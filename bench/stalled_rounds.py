"""How rounds of policy iteration end from where a run stopped.

Not a test. Restores a ``basil evolve`` run directory's last checkpoint (its archive, its
validation means), takes the start a round of the next generation would take (the best
by validation of the four fittest elites) and runs ``--rounds`` rounds from it, on the
episodes of the generations after the run's last (``bg.surrogate.iterate``, as the
toolbox calls it). Each line: the round's generation; whether it accepted a policy, and
then that policy's validation mean, beside the start's; the finalists its race ended
with, each with its paired gain in fitness over the start ± its standard error, the
episodes it ran and the first source that made it (the surrogate's genetic search, the
one-rule insertions or, on a full rule list, the edits); and the steps the round took. A round
whose finalists all lose tells of proposals that do not gain; one whose finalists are
ahead but unconfirmed after 1,500 episodes, of gains below what the race can tell.

    python bench/stalled_rounds.py runs/seed2 --rounds 3
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import machine  # noqa: E402

import basil_gp as bg  # noqa: E402
import basil_gp.search.edits as edits  # noqa: E402
from basil_gp.app.run import run_toolbox  # noqa: E402
from basil_gp.app.run_dir import load_run, restore_checkpoint  # noqa: E402
from basil_gp.engine.parallel import ProcessPoolMap  # noqa: E402
from basil_gp.search import algorithms, surrogate  # noqa: E402
from basil_gp.search.toolbox import ITERATE_KEY  # noqa: E402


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
    finalists: list[tuple] = []  # the round's, as its race left them (none: no race)
    source: dict[str, str] = {}  # a proposal's text: where it came from
    paired_gain = edits._paired_gain

    def paired(pool, returns, lam):  # its last call in a race sees the finalists
        mean, se = paired_gain(pool, returns, lam)
        finalists[:] = [(float(m), float(e), returns.shape[1], source.get(bg.unparse(p), "?"))
                        for m, e, p in zip(mean, se, pool[1:])]
        return mean, se

    def sourced(fn, name: str, policy_of=lambda found: found):
        def wrapper(*a, **k):
            found = fn(*a, **k)
            for item in found:
                source.setdefault(bg.unparse(policy_of(item)), name)
            return found
        return wrapper

    edits._paired_gain = paired
    surrogate.surrogate_search = sourced(surrogate.surrogate_search, "searched")
    surrogate.insertions = sourced(surrogate.insertions, "inserted")
    edits.propose = sourced(edits.propose, "edited", lambda e: e.policy)
    print(f"command: {machine.command()}")
    print(f"machine: {machine.describe()}")
    with ProcessPoolMap(args.workers) as pool:
        toolbox = run_toolbox(config, spec, pool)
        _, archive, logbook = restore_checkpoint(state, toolbox, Path(args.run))
        lam = toolbox.evaluator.lam
        start = algorithms._best_validated(toolbox, archive.top(algorithms.ITERATE_FROM), lam)
        last = logbook[-1]["gen"]
        validation = float(toolbox.validate([start])[0])
        print(f"{spec.id} seed {config.seed}, after generation {last}: the start validates "
              f"at {validation:.2f} ({len(start)} rules, {start.complexity} predicates)\n")
        print("| generation | accepted (its validation) "
              "| finalists: paired gain ± se (episodes, source) | steps |")
        print("|---|---|---|---|")
        for gen in range(last + 1, last + 1 + args.rounds):
            taken = toolbox.steps_taken()
            source.clear()
            finalists.clear()
            better, record = surrogate.iterate(start, toolbox, key=ITERATE_KEY + gen)
            steps = toolbox.steps_taken() - taken
            accepted = (f"{float(toolbox.validate([better])[0]):.2f}" if record["accepted"]
                        else "no")
            ends = "; ".join(f"{m:+.2f} ± {e:.2f} ({n}, {where})"
                             for m, e, n, where in finalists)
            print(f"| {gen} | {accepted} | {ends or '–'} | {steps / 1e6:.2f} M |", flush=True)


if __name__ == "__main__":
    main()
