"""Greedy single-edit local search on Acrobot-v1, racing, far past any search budget.

It starts from the 3-rule dead-zone policy that the best searches end on
(``bench/acrobot_dead_zone.basil``) or from ``--start FILE``, and shows what one edit at a
time, judged on thousands of episodes, finds beyond it:

    python bench/acrobot_local_search.py [--start FILE] [--rounds 4] [--episodes 2000]

Each round lists every policy one edit away from the current one: a one-predicate rule
inserted at any position or put in place of a rule (any variable, operator, grid threshold
and action), a predicate added to a rule, or a predicate's operator and threshold changed.
All of them race on 200 validation episodes; the best 60 run the full ``--episodes``
validation episodes (seeds 500,000 + i), and the search moves to the best of those by
validation mean − λ · predicates, while that improves. The last policy gets the 1,000
held-out test episodes of every basil-gp figure (seeds 1,000,000 + i) and 10,000 more
(seeds 2,000,000 + i), which show how far the test draw sits from its true mean.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import machine  # noqa: E402

from basil_gp import evaluate, parse, unparse  # noqa: E402
from basil_gp.base.tasks import get_task, threshold_sets  # noqa: E402
from basil_gp.language.policy import Policy, Predicate, Rule  # noqa: E402
from basil_gp.search.evaluator import test_seeds, validation_seeds  # noqa: E402
from basil_gp.search.toolbox import task_defaults  # noqa: E402

TASK = "Acrobot-v1"
START = Path(__file__).resolve().parent / "acrobot_dead_zone.basil"
RACE_EPISODES, FINALISTS = 200, 60


def neighbours(policy: Policy, grid, n_actions: int, max_rules: int, max_predicates: int):
    """Every policy one edit away from ``policy`` (see the module docstring)."""
    rules = [
        Rule((Predicate(d, op, float(t)),), a)
        for d, values in enumerate(grid)
        for op in "<>"
        for t in values
        for a in range(n_actions)
    ]
    out = []
    if len(policy) < max_rules:
        for pos in range(len(policy) + 1):
            out += [Policy([*policy[:pos], r, *policy[pos:]], policy.fallback) for r in rules]
    for i in range(len(policy)):
        out += [Policy([*policy[:i], r, *policy[i + 1 :]], policy.fallback) for r in rules]
    for i, rule in enumerate(policy):
        edited = []
        if len(rule.predicates) < max_predicates:
            edited += [
                Rule((*rule.predicates, Predicate(d, op, float(t))), rule.action)
                for d, values in enumerate(grid)
                for op in "<>"
                for t in values
            ]
        for k, pred in enumerate(rule.predicates):
            for op in "<>":
                for t in grid[pred.dim]:
                    preds = list(rule.predicates)
                    preds[k] = Predicate(pred.dim, op, float(t))
                    edited.append(Rule(tuple(preds), rule.action))
        out += [Policy([*policy[:i], r, *policy[i + 1 :]], policy.fallback) for r in edited]
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--start", default=START, help="a policy file")
    parser.add_argument("--rounds", type=int, default=4)
    parser.add_argument("--episodes", type=int, default=2000, help="validation episodes")
    args = parser.parse_args()
    spec = get_task(TASK)
    defaults = task_defaults(spec)
    lam = defaults["lam"]
    grid = threshold_sets(spec, n=defaults["n_thresholds"], seed=0)
    policy = parse(Path(args.start).read_text(encoding="utf-8"), task=spec)
    val = validation_seeds(args.episodes)
    print(f"command: {machine.command()}")
    print(f"machine: {machine.describe()}")
    mean = float(evaluate(policy, TASK, seeds=val).mean())
    print(f"start: validation {mean:.2f}, {policy.n_rules} rules, {policy.complexity} predicates")
    started = time.perf_counter()
    for round_ in range(1, args.rounds + 1):
        cands = neighbours(policy, grid, spec.n_actions, defaults["max_rules"],
                           defaults["max_predicates"])
        race = evaluate(cands, TASK, seeds=val[:RACE_EPISODES]).mean(axis=1)
        finalists = [cands[i] for i in np.argsort(-race, kind="stable")[:FINALISTS]]
        means = evaluate(finalists, TASK, seeds=val).mean(axis=1)
        scores = means - lam * np.array([p.complexity for p in finalists])
        best = int(np.argmax(scores))
        if scores[best] <= mean - lam * policy.complexity:
            print(f"round {round_}: {len(cands)} neighbours, none better; stop")
            break
        policy, mean = finalists[best], float(means[best])
        print(f"round {round_}: {len(cands)} neighbours, validation {mean:.2f}, "
              f"{policy.n_rules} rules, {policy.complexity} predicates "
              f"({time.perf_counter() - started:.0f} s)", flush=True)
    print()
    print(unparse(policy, spec, names=True))
    test = evaluate(policy, TASK, seeds=test_seeds(1000))[0]
    more = evaluate(policy, TASK, seeds=2_000_000 + np.arange(10_000))[0]
    print(f"held-out test (1,000 episodes):  {test.mean():.2f} ± {test.std():.2f}")
    print(f"10,000 more episodes:            {more.mean():.2f} ± "
          f"{more.std() / np.sqrt(more.size):.2f} (standard error)")


if __name__ == "__main__":
    main()
