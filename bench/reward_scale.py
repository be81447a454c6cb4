"""The same task in other reward units: λ derived from the return scale against a fixed λ.

CartPole-v1's rewards multiplied by a factor c (a callable task, so no documented profile:
the Gymnasium path and the derived defaults), searched with the derived λ (``LAM_SHARE`` of
the return scale) and with the schema's former fixed λ = 1: the held-out test return over
1,000 episodes, divided by c, and the policy's size. With the fixed λ a predicate costs
a hundred times more of the return at c = 0.01 and a hundred times less at c = 100.

    python bench/reward_scale.py                  # c = 0.01, 1, 100; seed 0; 5 generations
    python bench/reward_scale.py --generations 3 --scales 0.01 1
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym

import basil_gp as bg
from basil_gp.base.tasks import return_scale
from basil_gp.search.evaluator import test_seeds


def scaled_cartpole(factor: float):
    """A zero-argument callable: CartPole-v1 with every reward multiplied by ``factor``."""

    def make() -> gym.Env:
        return gym.wrappers.TransformReward(gym.make("CartPole-v1"), lambda r: r * factor)

    return make


def run(factor: float, lam: float | None, seed: int, generations: int, population: int):
    """One search; its chosen policy's held-out figures, in CartPole's own units."""
    spec = bg.get_task(scaled_cartpole(factor), name=f"CartPole-v1 x {factor:g}")
    settings = {} if lam is None else {"lam": lam}
    toolbox = bg.make_toolbox(spec, seed=seed, **settings)
    started = time.perf_counter()
    archive, _ = bg.algorithms.basil(
        toolbox.population(n=population), toolbox, cxpb=0.5, mutpb=0.9, ngen=generations,
        n_elites=max(1, population // 4), verbose=False,
    )
    best = bg.simplify(bg.algorithms.select_final(archive, toolbox), spec)
    elapsed = time.perf_counter() - started
    returns = bg.evaluate(best, spec, seeds=test_seeds(1000))[0] / factor
    return dict(factor=factor, lam=toolbox.config["lam"], scale=return_scale(spec),
                test=float(returns.mean()), rules=len(best), predicates=best.complexity,
                seconds=elapsed, policy=bg.unparse(best).replace("\n", " | "))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scales", type=float, nargs="+", default=[0.01, 1.0, 100.0])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--generations", type=int, default=5)
    parser.add_argument("--population", type=int, default=30)
    args = parser.parse_args()
    print("| c | λ | return scale | held-out test / c | rules | predicates | search |")
    print("|---|---|---|---|---|---|---|")
    for factor in args.scales:
        for lam in (None, 1.0):
            r = run(factor, lam, args.seed, args.generations, args.population)
            which = f"{r['lam']:g} (derived)" if lam is None else f"{r['lam']:g} (fixed)"
            print(f"| {factor:g} | {which} | {r['scale']:g} | {r['test']:.2f} | {r['rules']} "
                  f"| {r['predicates']} | {r['seconds']:.0f} s |  `{r['policy']}`", flush=True)


if __name__ == "__main__":
    main()
