"""Environment steps per second: ``basil_gp.engine.rollouts`` vs a plain Gymnasium loop.

On one core (BLAS/OpenMP threads pinned to 1 before NumPy loads), for each native task
and two populations of 200 policies: "random" (random 1-5-rule policies, as a first
generation) and "evolved" (variants of hand-written good policies with thresholds moved
and random rules inserted, as a population after some search). The engine runs each
population x 100 episodes in one call, once per backend (``numba``: the compiled kernels,
the default; ``numpy``: the array kernels); the plain loop (``gymnasium.make`` +
``env.step`` + ``Policy.act``) runs the same policies on the first 3 of those seeds.
Figures are medians of several repeats, side by side in one run; the ratio is the
default backend's.

    env -u OPENBLAS_CORETYPE python bench/throughput.py [--repeats 5]

A second table measures the Gymnasium path (``backend="gymnasium"``, what every task
without a native kernel runs on) against the same plain loop, on the same episodes:
LunarLander-v3 and the native tasks forced through it; the ratio there is the loop's
rate over the engine's (the engine's overhead per step, 1.0 is none; below 1.0 on
LunarLander-v3, whose engine copies take Gymnasium's step with less Python,
``basil_gp.engine.fast_lander``).
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import platform  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from machine import cpu_model  # noqa: E402
from policies import evolved_like, random_policies  # noqa: E402

from basil_gp.engine import evaluate, starts  # noqa: E402

TASKS = ("CartPole-v1", "MountainCar-v0", "Acrobot-v1")
GENERIC_TASKS = ("LunarLander-v3", "CartPole-v1", "MountainCar-v0")
SEED = 1_000_000


def engine_rate(policies, task, episodes, repeats, backend) -> tuple[float, int]:
    run = evaluate(policies, task, episodes=episodes, seed=SEED, details=True, backend=backend)
    steps = int(run.lengths.sum())  # (also compiles the kernels, or loads them, first)
    rates = []
    for _ in range(repeats):
        starts.forget()  # count Gymnasium's resets too
        t = time.perf_counter()
        evaluate(policies, task, episodes=episodes, seed=SEED, backend=backend)
        rates.append(steps / (time.perf_counter() - t))
    return statistics.median(rates), steps


def generic_rates(policies, task, episodes, repeats) -> tuple[float, float, int]:
    """Steps per second of the Gymnasium path and of the plain loop, same episodes."""
    steps = int(evaluate(policies, task, episodes=episodes, seed=SEED, details=True,
                         backend="gymnasium").lengths.sum())
    engine, loop = [], []
    for _ in range(repeats):
        t = time.perf_counter()
        evaluate(policies, task, episodes=episodes, seed=SEED, backend="gymnasium")
        engine.append(steps / (time.perf_counter() - t))
        loop.append(gym_rate(policies, task, episodes, 1)[0])
    return statistics.median(engine), statistics.median(loop), steps


def gym_rate(policies, task, episodes, repeats) -> tuple[float, int]:
    env = gym.make(task)
    rates = []
    for _ in range(repeats):
        n = 0
        t = time.perf_counter()
        for policy in policies:
            for i in range(episodes):
                obs, _ = env.reset(seed=SEED + i)
                while True:
                    obs, _, terminated, truncated, _ = env.step(policy.act(obs))
                    n += 1
                    if terminated or truncated:
                        break
        rates.append(n / (time.perf_counter() - t))
    return statistics.median(rates), n


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--policies", type=int, default=200)
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--gym-episodes", type=int, default=3)
    parser.add_argument("--generic-policies", type=int, default=20)
    parser.add_argument("--generic-episodes", type=int, default=5)
    parser.add_argument("--only-generic", action="store_true",
                        help="only the Gymnasium path's table")
    args = parser.parse_args()
    env_prefix = "" if "OPENBLAS_CORETYPE" in os.environ else "env -u OPENBLAS_CORETYPE "
    print("command:", env_prefix + " ".join(["python"] + sys.argv))
    print(f"machine: {cpu_model()}, {os.cpu_count()} logical cores (1 used); "
          f"Python {platform.python_version()}, NumPy {np.__version__}, "
          f"Gymnasium {gym.__version__}")
    print(f"batch: {args.policies} policies x {args.episodes} episodes (seeds {SEED}+i) for "
          f"the engine, x {args.gym_episodes} for the loop; median of {args.repeats} (engine) "
          "/ 3 (loop) repeats")
    print(f"{'task':16s}{'population':>11s}{'numba steps/s':>15s}{'numpy steps/s':>15s}"
          f"{'gym steps/s':>13s}{'ratio':>7s}{'engine steps':>14s}{'mean length':>13s}")
    for task in () if args.only_generic else TASKS:
        for name, make in (("random", random_policies), ("evolved", evolved_like)):
            policies = make(task, args.policies, seed=1)
            rate, steps = engine_rate(policies, task, args.episodes, args.repeats, "numba")
            array_rate, _ = engine_rate(policies, task, args.episodes, args.repeats, "numpy")
            g_rate, _ = gym_rate(policies, task, args.gym_episodes, 3)
            mean = steps / (args.policies * args.episodes)
            print(f"{task:16s}{name:>11s}{rate:15,.0f}{array_rate:15,.0f}{g_rate:13,.0f}"
                  f"{rate / g_rate:7.0f}{steps:14,d}{mean:13.1f}")
    print()
    print(f"the Gymnasium path: {args.generic_policies} random policies x "
          f"{args.generic_episodes} episodes, median of {args.repeats} (each repeat runs "
          "the engine, then the loop)")
    print(f"{'task':16s}{'engine steps/s':>15s}{'loop steps/s':>14s}{'loop/engine':>13s}"
          f"{'steps':>10s}")
    for task in GENERIC_TASKS:
        policies = random_policies(task, args.generic_policies, seed=1)
        engine, loop, steps = generic_rates(policies, task, args.generic_episodes,
                                            args.repeats)
        print(f"{task:16s}{engine:15,.0f}{loop:14,.0f}{loop / engine:13.2f}{steps:10,d}")


if __name__ == "__main__":
    main()
