"""How noisy a task's returns are for the policies a search ranks, as shares of its scale.

Not a test. For each task, the fittest quarter of a set of policies (the first
generation of ``make_toolbox(TASK, seed=0).population(n=30)``, or with ``--archive`` the
fittest elites of a run's ``archive.json``) runs on the same episodes (reset seeds
1,000 + i). Printed per task: the return scale
(:func:`basil_gp.base.tasks.return_scale`), the median standard deviation of a policy's
return an episode, the median standard deviation of the paired difference of two
policies' returns an episode (what decides a ranking on common episodes), and the search
episodes a rule "the paired standard error within SHARE of the return scale" would give,
within 5 to 40.

    python bench/return_noise.py                  # the tasks never seen and LunarLander-v3
    python bench/return_noise.py --tasks LunarLander-v3 --archive runs/seed0/archive.json
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import unseen_envs  # noqa: E402,F401  (registers the tasks never seen)

import basil_gp as bg  # noqa: E402
from basil_gp.base.tasks import return_scale  # noqa: E402

TASKS = ["unseen_envs:UnseenCartPole-v1", "unseen_envs:UnseenMountainCar-v0",
         "unseen_envs:UnseenAcrobot-v1", "LunarLander-v3"]
SHARE = 0.0032  # the share at which LunarLander-v3's first generation gets its documented 20


def policies(task: str, archive: str | None, n: int) -> list[bg.Policy]:
    """The first generation of a search on ``task``, or the elites of ``archive``."""
    if archive is None:
        return bg.make_toolbox(task, seed=0).population(n=n)
    elites = json.loads(Path(archive).read_text())["elites"]
    elites.sort(key=lambda e: -e["fitness"])
    return [bg.parse(e["text"]) for e in elites[:n]]


def noise(task: str, archive: str | None, n: int, episodes: int) -> dict:
    """The noise of the fittest quarter of :func:`policies` on ``episodes`` episodes."""
    spec = bg.get_task(task)
    pool = policies(task, archive, n)
    returns = bg.evaluate(pool, spec, seeds=range(1000, 1000 + episodes))
    fittest = returns[np.argsort(-returns.mean(axis=1))[: max(2, len(pool) // 4)]]
    raw = float(np.median(fittest.std(axis=1, ddof=1)))
    paired = float(np.median([np.std(a - b, ddof=1)
                              for a, b in itertools.combinations(fittest, 2)]))
    scale = return_scale(spec)
    rule = min(40, max(5, math.ceil((paired / (SHARE * scale)) ** 2))) if scale else 5
    return dict(task=spec.id, scale=scale, policies=len(fittest), raw=raw, paired=paired,
                rule=rule)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", nargs="+", default=TASKS)
    parser.add_argument("--archive", help="a run's archive.json: its fittest elites")
    parser.add_argument("--policies", type=int, default=30)
    parser.add_argument("--episodes", type=int, default=20)
    args = parser.parse_args()
    print("| task | return scale | policies | std an episode | paired std an episode "
          "| share of the scale (std; paired) | episodes by the rule |")
    print("|---|---|---|---|---|---|---|")
    for task in args.tasks:
        r = noise(task, args.archive, args.policies, args.episodes)
        shares = (f"{100 * r['raw'] / r['scale']:.2f} %; {100 * r['paired'] / r['scale']:.2f} %"
                  if r["scale"] else "–")
        print(f"| {r['task']} | {r['scale']:g} | {r['policies']} | {r['raw']:.2f} "
              f"| {r['paired']:.2f} | {shares} | {r['rule']} |", flush=True)


if __name__ == "__main__":
    main()
