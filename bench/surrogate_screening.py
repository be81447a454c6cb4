"""Where policy iteration's proposals come from, scored on real episodes (LunarLander-v3).

From each start policy, branch values are recorded as one round of
:func:`basil_gp.search.surrogate.iterate` records them (16 episodes, the task's branch
settings), and three sets of 32 proposals are made from them:

- ``search + insertions``: the genetic search on the surrogate (the three trust radii)
  and the one-rule insertions, with the edits of a full rule list, shortlisted as a
  round did before it screened mutants;
- ``random mutants``: 32 distinct single mutants (``toolbox.mutate``);
- ``screened mutants``: the 32 best by the surrogate of 1,000 single mutants, policies
  that act alike on every recorded state counted once (:func:`screened_mutants`).

Every distinct proposal and the start then run the same fresh episodes (paired), and
each set is scored by its members' real gains in fitness: the best, second and fourth,
how many gain, and the rank correlation of the surrogate's prediction with the real gain.

    python bench/surrogate_screening.py [--starts FILE] [--episodes 200] [--workers 2]

The starts (``bench/results/surrogate-starts.json``) are four policies of a search from
scratch at validation means of about −30, 50, 100 and 140, as rows of its checkpoint's
``validated`` list (``[policy text, episodes, mean]``).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import machine  # noqa: E402

import basil_gp as bg  # noqa: E402
from basil_gp.engine import branch_values  # noqa: E402
from basil_gp.engine.parallel import ProcessPoolMap  # noqa: E402
from basil_gp.search.edits import branch_settings  # noqa: E402
from basil_gp.search.evaluator import improve_seeds  # noqa: E402
from basil_gp.search.surrogate import Surrogate, round_proposals  # noqa: E402

PROPOSALS = 32
STARTS = os.path.join(os.path.dirname(os.path.abspath(__file__)), "results",
                      "surrogate-starts.json")


def searched_and_inserted(policy, surrogate, data, tb):
    return round_proposals(policy, data, tb, k=PROPOSALS)[1]


def random_mutants(policy, surrogate, data, tb):
    found: dict = {}
    while len(found) < PROPOSALS:
        (child,) = tb.mutate(tb.clone(policy))
        if child.key() != policy.key():
            found.setdefault(child.key(), child)
    return list(found.values())


def screened_mutants(policy, surrogate, tb, n=1000, k=PROPOSALS):
    """The ``k`` best by ``surrogate``'s fitness of ``n`` single mutants of ``policy``,
    none acting as ``policy`` does on every recorded state."""
    own = surrogate.actions(policy).tobytes()
    best: dict = {}
    for _ in range(n):
        (child,) = tb.mutate(tb.clone(policy))
        fitness, key = surrogate.scored(child)
        if key != own and (key not in best or best[key][0] < fitness):
            best[key] = (fitness, child)
    return [p for _, p in sorted(best.values(), key=lambda item: -item[0])[:k]]


def screened(policy, surrogate, data, tb):
    return screened_mutants(policy, surrogate, tb)


SETS = (("search + insertions", searched_and_inserted), ("random mutants", random_mutants),
        ("screened mutants", screened))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--starts", default=STARTS, help="a JSON file of start policies")
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    print(f"command: {machine.command()}")
    print(f"machine: {machine.describe()}")
    with open(args.starts) as f:
        starts = [row[0] for row in json.load(f)["starts"]]
    with ProcessPoolMap(args.workers) as pool:
        tb = bg.make_toolbox("LunarLander-v3", seed=args.seed, map=pool, chunk_size=1)
        lam = tb.evaluator.lam
        print("| start (mean here) | proposals | real gain: best, 2nd, 4th | > 0 | > +5 "
              "| rank correlation |")
        print("|---|---|---|---|---|---|")
        for n, text in enumerate(starts):
            t = time.perf_counter()
            policy = bg.parse(text, task=tb.spec)
            branch, check = improve_seeds(args.seed, 0, 16, args.episodes, key=77 + n)
            data = branch_values(policy, tb.spec, branch, map=pool, **branch_settings(tb))
            surrogate = Surrogate(data, policy, lam)
            sets = {name: make(policy, surrogate, data, tb) for name, make in SETS}
            distinct = {p.key(): p for found in sets.values() for p in found}
            returns, _ = tb.evaluator.returns([policy, *distinct.values()], check, map=pool)
            base = float(returns[0].mean())
            real = {key: float(row.mean()) - base - lam * (p.complexity - policy.complexity)
                    for (key, p), row in zip(distinct.items(), returns[1:])}
            for name, found in sets.items():
                gains = np.array([real[p.key()] for p in found])
                predicted = np.array([surrogate.fitness(p) for p in found])
                top = np.sort(gains)[::-1]
                ranks = [np.argsort(np.argsort(v)) for v in (predicted, gains)]
                corr = np.corrcoef(*ranks)[0, 1] if len(gains) > 2 else float("nan")
                cells = ", ".join(f"{top[i]:+.1f}" if len(top) > i else "–" for i in (0, 1, 3))
                print(f"| {n}: {base:.1f} | {name} | {cells} | {np.sum(gains > 0)} "
                      f"| {np.sum(gains > 5)} | {corr:+.2f} |", flush=True)
            print(f"(start {n}: {time.perf_counter() - t:.0f} s)", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
