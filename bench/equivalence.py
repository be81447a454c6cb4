"""Full equivalence check: ``basil_gp.engine.rollouts`` against Gymnasium's step loop.

For each native task, 1,000 episodes of random rule policies and 1,000 of hand-written
ones, on both backends (the Numba-compiled kernels and the NumPy array kernels); every
return, length, observation statistic and rule count must be equal (==).

    python bench/equivalence.py [--episodes-per-policy 10] [--backend numba numpy]
"""

from __future__ import annotations

import argparse
import platform
import sys
import time

import gymnasium as gym
import numpy as np

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from policies import HAND_WRITTEN, random_policies  # noqa: E402

from basil_gp.engine import evaluate  # noqa: E402
from basil_gp.engine.reference import reference_episode  # noqa: E402

TASKS = ("CartPole-v1", "MountainCar-v0", "Acrobot-v1")
SEED = 1_000_000


def compare(task: str, policies, seeds, label: str, backends) -> int:
    runs = {
        b: evaluate(policies, task, seeds=seeds, details=True, max_batch=509, backend=b)
        for b in backends
    }
    env = gym.make(task)
    mismatches = 0
    ref_counts = np.zeros_like(next(iter(runs.values())).rule_counts)
    for i, policy in enumerate(policies):
        for j, s in enumerate(seeds):
            ref = reference_episode(policy, env, s)
            ref_counts[i, : len(policy)] += ref.rule_counts[:-1]
            ref_counts[i, -1] += ref.rule_counts[-1]
            for backend, got in runs.items():
                fields = {
                    "return": (got.returns[i, j], ref.ret),
                    "length": (got.lengths[i, j], ref.length),
                    "state_mean": (got.state_mean[i, j], ref.state_mean),
                    "state_min": (got.state_min[i, j], ref.state_min),
                    "state_max": (got.state_max[i, j], ref.state_max),
                }
                for name, (a, b) in fields.items():
                    if not np.array_equal(a, b):
                        mismatches += 1
                        print(f"  MISMATCH {task} {label} {backend} policy {i} seed {s} "
                              f"{name}: {a} != {b}")
    for backend, got in runs.items():
        for i in np.flatnonzero((ref_counts != got.rule_counts).any(axis=1)):
            mismatches += 1
            print(f"  MISMATCH {task} {label} {backend} policy {i} rule_counts "
                  f"{got.rule_counts[i]} != {ref_counts[i]}")
    env.close()
    n = len(policies) * len(seeds)
    lengths = next(iter(runs.values())).lengths
    print(f"{task:15s} {label:12s} {n:5d} episodes x {len(runs)} backends, "
          f"{int(lengths.sum()):8d} steps, lengths {lengths.min()}..{lengths.max()}, "
          f"mismatches {mismatches}")
    return mismatches


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes-per-policy", type=int, default=10)
    parser.add_argument("--backend", nargs="+", choices=("numba", "numpy"),
                        default=["numba", "numpy"])
    args = parser.parse_args()
    print("command:", " ".join([sys.executable] + sys.argv))
    print(f"python {platform.python_version()}, numpy {np.__version__}, "
          f"gymnasium {gym.__version__}")
    total = 0
    start = time.perf_counter()
    for task in TASKS:
        k = args.episodes_per_policy
        rand = random_policies(task, 1000 // k, seed=7)
        total += compare(task, rand, [SEED + i for i in range(k)], "random", args.backend)
        hand = HAND_WRITTEN[task]
        seeds = [SEED + i for i in range(1000 // len(hand))]
        total += compare(task, hand, seeds, "hand-written", args.backend)
    print(f"total mismatches: {total}  ({time.perf_counter() - start:.0f} s)")
    return 1 if total else 0


if __name__ == "__main__":
    raise SystemExit(main())
