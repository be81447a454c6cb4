"""How far the surrogate fitness of policy iteration can be trusted, on LunarLander-v3.

From one policy, branch values are recorded on 16 episodes (24 points each, actions held
15 steps); a genetic search on the surrogate of half of them proposes 16 policies; each
is then scored three ways: the surrogate gain on its own half ("fit"), on the other
half ("held-out") and the real gain in mean return over 60 fresh episodes ("real").
Settings compared: no trust radius, a 5 % radius (the most recorded decisions a
proposal may change), the 5 % radius with values that count 60 steps after the held
action instead of the whole episode, then with the policy's own action held as the
baseline (as the surrogate once compared) against the policy followed (as it does now),
and last the exhaustive one-rule insertions (:func:`basil_gp.search.surrogate.insertions`,
radii 5, 10 and 20 %) in place of the genetic search.

    python bench/surrogate_study.py [--seed 0] [--workers 2]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import machine  # noqa: E402

import basil_gp as bg  # noqa: E402
from basil_gp.engine import branch_values  # noqa: E402
from basil_gp.engine.arrays import compile_policies  # noqa: E402
from basil_gp.engine.branching import record_episode  # noqa: E402
from basil_gp.engine.generic import rollout_generic  # noqa: E402
from basil_gp.engine.parallel import ProcessPoolMap  # noqa: E402
from basil_gp.search.evaluator import improve_seeds  # noqa: E402
from basil_gp.search.surrogate import Surrogate, insertions, split, surrogate_search  # noqa: E402

START = (
    "if y > 1.35 then noop elif angle > 0.4 then fire_right "
    "elif vy < -0.45 then fire_main else fire_left"
)
# name, trust radius, horizon, baseline (policy "followed" or its own action "held"),
# proposals ("search": the genetic search; "insert": one-rule insertions)
SETTINGS = (
    ("no trust radius", None, None, "held", "search"),
    ("5 % radius", 0.05, None, "held", "search"),
    ("5 % radius, 60-step values", 0.05, 60, "held", "search"),
    ("5 % radius, 60-step values, policy followed", 0.05, 60, "followed", "search"),
    ("insertions, 60-step values, policy followed", None, 60, "followed", "insert"),
)


def with_own_action_held(data, policy, spec, seeds, horizon):
    """``data`` with the policy's own action held ``data.hold`` steps at each point, as
    every other action is, in place of the policy followed (the engine records the
    latter): replay each point's action prefix from its seed and hold the action."""
    limit = spec.max_episode_steps
    actions = [record_episode(policy, spec, int(s), limit)[1] for s in seeds]
    own = np.array([policy.act(o) for o in data.obs])
    prefixes, stops, item_seeds = [], [], []
    for e, t, a in zip(data.episode, data.step, own):
        prefixes.append(np.concatenate([actions[e][:t], np.full(data.hold, a, np.int64)]))
        stops.append(-1 if horizon is None else t + data.hold + horizon)
        item_seeds.append(int(seeds[e]))
    run, _ = rollout_generic(compile_policies([policy]), spec, item_seeds, limit,
                             prefixes=prefixes, stop_steps=np.array(stops, dtype=np.int64))
    returns = np.array(data.returns, dtype=np.float64)
    returns[np.arange(len(own)), own] = run.returns[0]
    return dataclasses.replace(data, returns=returns, follow=None)


def study(tb, pool, start, radius, horizon, baseline, proposals, seed):
    spec, lam = tb.spec, tb.evaluator.lam
    branch, check = improve_seeds(seed, 0, 16, 60, key=9)
    data = branch_values(start, spec, branch, max_points=24, hold=15, horizon=horizon,
                         map=pool)
    if baseline == "held":
        data = with_own_action_held(data, start, spec, branch, horizon)
    fit = Surrogate(split(data, 0), start, lam, radius)
    held = Surrogate(split(data, 1), start, lam)
    if proposals == "insert":
        found = insertions(start, fit, tb.space, trust=(0.05, 0.1, 0.2), k=6)[:16]
    else:
        found = surrogate_search(start, fit, tb, population=300, generations=40, k=16)
    returns, _ = tb.evaluator.returns([start, *found], check, map=pool)
    real = returns[1:].mean(axis=1) - returns[0].mean()
    return (
        np.array([fit.gain(p) for p in found]),
        np.array([held.gain(p) for p in found]),
        real,
        np.array([fit.changed(p) for p in found]),
    )


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args(argv)
    print(f"command: {machine.command()}")
    print(f"machine: {machine.describe()}")
    with ProcessPoolMap(args.workers) as pool:
        tb = bg.make_toolbox("LunarLander-v3", seed=args.seed, map=pool, chunk_size=1)
        start = bg.parse(START, task=tb.spec)
        print(f"from: {START}")
        print("| setting | changed decisions | fit gain | held-out gain "
              "| real gain (min, median, max) |")
        print("|---|---|---|---|---|")
        for name, *setting in SETTINGS:
            t = time.perf_counter()
            fit, held, real, changed = study(tb, pool, start, *setting, args.seed)
            print(
                f"| {name} | {changed.min():.0%}–{changed.max():.0%} | {np.median(fit):+.1f} | "
                f"{np.median(held):+.1f} | {real.min():+.1f}, {np.median(real):+.1f}, "
                f"{real.max():+.1f} | ({time.perf_counter() - t:.0f} s)",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
