"""How policy iteration's proposals fare on real LunarLander-v3 episodes.

Not a test. From a start policy (default: B1+A of `bench/lunarlander_components.py`,
which hovers and crashes, about -5), record branch values on 16 episodes (24 points
each, actions held 15 steps) with whole-episode values and with values counted 60 steps
after; make the one-rule insertions of distinct shapes (`bg.surrogate.insertions`,
`distinct=True`) and race the 40 the surrogate ranks best on 10 real episodes, then the
8 best of those on 100 others. Each line: the proposal's rank by the surrogate, its
predicted gain, its gain on the 10 and on the 100 episodes, the share of recorded
decisions it changes and the rule. The surrogate's ranking misjudges how far a new rule
moves the states visited, so the rule that really gains is seldom its first: hence the
race of many proposals on a few episodes each (`bg.surrogate.iterate`).

    python bench/lunarlander_proposals.py [--start B1+A] [--workers 2]
"""

from __future__ import annotations

import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import machine  # noqa: E402
import numpy as np  # noqa: E402
from lunarlander_components import policy_text  # noqa: E402

import basil_gp as bg  # noqa: E402
from basil_gp.engine import branch_values  # noqa: E402
from basil_gp.engine.parallel import ProcessPoolMap  # noqa: E402
from basil_gp.search.evaluator import Evaluator  # noqa: E402
from basil_gp.search.surrogate import INSERT_TRUST, Surrogate, insertions  # noqa: E402

TASK = "LunarLander-v3"


def inserted(candidate, start):
    """The position and rule ``candidate`` inserted into ``start``."""
    rules, old = list(candidate), list(start)
    i = next(i for i in range(len(rules)) if i >= len(old) or rules[i] != old[i])
    return i, rules[i]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--start", default="B1+A", help="groups, as lunarlander_components")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args(argv)
    print(f"command: {machine.command()}")
    print(f"machine: {machine.describe()}")
    tb = bg.make_toolbox(TASK, seed=0)
    start = bg.parse(policy_text(args.start), task=TASK)
    with ProcessPoolMap(args.workers) as pool:
        evaluator = Evaluator(TASK, lam=0.0, chunk_size=1)
        for name, horizon in (("whole-episode values", {}), ("60-step values", {"horizon": 60})):
            data = branch_values(start, TASK, range(1000, 1016), max_points=24, hold=15,
                                 map=pool, **horizon)
            s = Surrogate(data, start, lam=tb.evaluator.lam)
            found = insertions(start, s, tb.space, trust=INSERT_TRUST, k=400, distinct=True)
            found.sort(key=s.fitness, reverse=True)
            shapes, raced = set(), []
            for p in found:  # one per shape over all radii, as many as the race takes
                i, rule = inserted(p, start)
                shape = (i, rule.action, tuple(sorted(q.dim for q in rule.predicates)))
                if shape not in shapes:
                    shapes.add(shape)
                    raced.append(p)
            raced = raced[:40]
            first, _ = evaluator.returns([start, *raced], range(2000, 2010), map=pool)
            gain10 = first[1:].mean(axis=1) - first[0].mean()
            best = np.argsort(-gain10, kind="stable")[:8]
            more, _ = evaluator.returns([start, *(raced[i] for i in best)], range(3000, 3100),
                                        map=pool)
            print(f"\n{args.start} ({more[0].mean():.1f} on the 100 episodes), {name}: "
                  f"{len(found)} insertions, the surrogate's best {len(raced)} raced")
            print("| rank | predicted | gain, 10 episodes | gain, 100 episodes | changes | rule |")
            print("|---|---|---|---|---|---|")
            for row, i in zip(more[1:], best):
                p = raced[i]
                position, rule = inserted(p, start)
                text = bg.unparse(bg.Policy([rule], 0), task=TASK, names=True).splitlines()[0]
                print(f"| {i + 1} | {s.gain(p):+.1f} | {gain10[i]:+.1f} | "
                      f"{row.mean() - more[0].mean():+.1f} | {s.changed(p):.0%} | "
                      f"rule {position + 1}: `{text[3:]}` |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
