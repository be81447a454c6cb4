"""How a LunarLander-v3 policy's episodes end: landings, crashes and time-outs.

Not a test. Runs a policy file on the held-out test episodes (reset seeds 1,000,000 +
i, plain Gymnasium, ``Policy.act``) and prints, for each way an episode ends, its
share, mean return, mean length and how many steps fired an engine; then the state at
first leg contact, landings against crashes: how fast the lander came down (vy), how
fast it drifted (vx) and how tilted it was. An episode is a landing where its last
reward is +100 (the lander came to rest), a crash where it is -100 (the body touched
the ground or the lander left the screen), a time-out where the time limit ended it.

    python bench/lunarlander_outcomes.py bench/lunarlander_best.basil [--episodes 1000]
"""

from __future__ import annotations

import argparse
import os
import sys

import gymnasium as gym
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import machine  # noqa: E402

import basil_gp as bg  # noqa: E402

TASK = "LunarLander-v3"
KINDS = ("landing", "crash", "time-out", "other")


def episode(policy: bg.Policy, env, seed: int) -> dict:
    """One test episode: its return, length, engine steps, how it ended and the state
    at first leg contact (the final state where the legs never touched)."""
    ob, _ = env.reset(seed=seed)
    total, steps, fired, contact = 0.0, 0, 0, None
    while True:
        action = policy.act(ob)
        if contact is None and ob[6] + ob[7] > 0:
            contact = ob.copy()
        ob, reward, terminated, truncated, _ = env.step(action)
        total, steps, fired = total + float(reward), steps + 1, fired + (action != 0)
        if terminated or truncated:
            break
    kind = ("time-out" if truncated and not terminated else
            "landing" if reward == 100 else "crash" if reward == -100 else "other")
    return dict(ret=total, steps=steps, fired=fired, kind=kind,
                contact=ob.copy() if contact is None else contact)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("policy", help="a policy file in LunarLander-v3's names or s[i]")
    parser.add_argument("--episodes", type=int, default=1000)
    args = parser.parse_args(argv)
    with open(args.policy, encoding="utf-8") as f:
        policy = bg.parse(f.read(), task=TASK)
    env = gym.make(TASK)
    rows = [episode(policy, env, int(seed)) for seed in bg.test_seeds(args.episodes)]
    print(f"command: {machine.command()}")
    print(f"machine: {machine.describe()}")
    returns = np.array([r["ret"] for r in rows])
    print(f"{args.policy}: mean {returns.mean():.2f} ± {returns.std():.2f} over "
          f"{len(rows)} test episodes\n")
    print("| end | share | mean return | steps | engine steps |")
    print("|---|---|---|---|---|")
    for kind in KINDS:
        part = [r for r in rows if r["kind"] == kind]
        if part:
            print(f"| {kind} | {len(part) / len(rows):.1%} | "
                  f"{np.mean([r['ret'] for r in part]):.1f} | "
                  f"{np.mean([r['steps'] for r in part]):.0f} | "
                  f"{np.mean([r['fired'] for r in part]):.0f} |")
    print("\nat first leg contact (share of the episodes of each end):\n")
    print("| end | vy < -0.5 | abs(vx) > 0.3 | abs(angle) > 0.2 |")
    print("|---|---|---|---|")
    for kind in ("landing", "crash"):
        states = np.array([r["contact"] for r in rows if r["kind"] == kind])
        if len(states):
            print(f"| {kind} | {np.mean(states[:, 3] < -0.5):.0%} | "
                  f"{np.mean(np.abs(states[:, 2]) > 0.3):.0%} | "
                  f"{np.mean(np.abs(states[:, 4]) > 0.2):.0%} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
