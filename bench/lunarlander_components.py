"""Which parts of a landing rule list matter on LunarLander-v3, and how far apart they are.

Not a test. The 8-rule landing policy below is built from four groups of rules, each a
few lines of the hand-written heuristic (`bench/lunarlander_seed.basil`, leg rule and
last two braking rules left out): braking (B1: fall fast, fire the main engine; B2: low
and falling, fire it), spin damping (R), keeping level against the drift (A) and
correcting the drift (D). Each combination listed is evaluated (in the groups' order,
fallback `noop`) on the held-out test episodes (reset seeds 1,000,000 + i), so the
steps a search must take from one to the next can be read off: how much a single
group, often a single rule, adds. Last, how policy iteration's surrogate sees the step
from B1+A to B1+B2+A (one rule): the share of the recorded decisions it changes and its
predicted gain, from branch values of B1+A on 16 episodes with the defaults (actions
held 15 steps, counted 60 steps after) and with whole-episode values.

    python bench/lunarlander_components.py [--episodes 1000] [--workers 2]
"""

from __future__ import annotations

import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import machine  # noqa: E402

import basil_gp as bg  # noqa: E402
from basil_gp.engine import branch_values  # noqa: E402
from basil_gp.engine.parallel import ProcessPoolMap  # noqa: E402
from basil_gp.search.evaluator import Evaluator  # noqa: E402
from basil_gp.search.surrogate import Surrogate  # noqa: E402

TASK = "LunarLander-v3"
GROUPS = {
    "B1": ["vy < -0.5 then fire_main"],
    "B2": ["y < 0.3 and vy < -0.15 then fire_main"],
    "R": ["angular_velocity > 0.1 then fire_right", "angular_velocity < -0.1 then fire_left"],
    "A": ["angle > 0.05 and vx < 0.05 then fire_right",
          "angle < -0.05 and vx > -0.05 then fire_left"],
    "D": ["vx > 0.1 and angle < 0.1 then fire_left",
          "vx < -0.1 and angle > -0.1 then fire_right"],
}
COMBINATIONS = ("B1", "B2", "A", "B1+A", "B1+B2", "B1+B2+A", "B1+R+A", "B1+B2+R+A",
                "B1+B2+R+D", "B1+B2+A+D", "B1+B2+R+A+D")


def policy_text(combination: str) -> str:
    rules = [rule for group in combination.split("+") for rule in GROUPS[group]]
    return "if " + "\nelif ".join(rules) + "\nelse noop"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=1000)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args(argv)
    print(f"command: {machine.command()}")
    print(f"machine: {machine.describe()}")
    policies = [bg.parse(policy_text(c), task=TASK) for c in COMBINATIONS]
    seeds = bg.test_seeds(args.episodes)
    with ProcessPoolMap(args.workers) as pool:
        evaluator = Evaluator(TASK, lam=0.0, chunk_size=1)
        returns, _ = evaluator.returns(policies, seeds, map=pool)
        print(f"| groups | rules | held-out test ({args.episodes} episodes) | ≥ 200 |")
        print("|---|---|---|---|")
        for combination, policy, r in zip(COMBINATIONS, policies, returns):
            print(f"| {combination} | {len(policy)} | {r.mean():.2f} ± {r.std():.2f} | "
                  f"{(r >= 200).mean():.0%} |", flush=True)
        before, after = (bg.parse(policy_text(c), task=TASK) for c in ("B1+A", "B1+B2+A"))
        for name, horizon in (("60-step values", {"horizon": 60}), ("whole episodes", {})):
            data = branch_values(before, TASK, range(1000, 1016), max_points=24, hold=15,
                                 map=pool, **horizon)
            s = Surrogate(data, before, lam=0.0)
            print(f"B1+A -> B1+B2+A, {name}: changes {s.changed(after):.1%} of the recorded "
                  f"decisions, predicted gain {s.gain(after):+.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
