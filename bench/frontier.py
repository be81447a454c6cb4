"""The trade-off study the paper promises, measured: held-out return against complexity.

For each task, on a fixed budget (no early stop, so every run costs the same):

- exact rule counts 1..6 (``n_rules=k``, the task's default λ) and a few values of λ
  (the task's default rule bound): the held-out return and size of the reported policy;
- BASIL with its MAP-Elites archive against the same loop with a plain elitist population
  in the archive's place (the K fittest distinct policies ever seen), same budget, same
  seeds: does the archive help, and by how much?

Every run is :func:`basil_gp.search.algorithms.basil` on :func:`basil_gp.make_toolbox`'s
toolbox; the reported policy is chosen as ``basil evolve`` chooses it
(:func:`~basil_gp.search.algorithms.select_final` on validation episodes, then ``simplify``) and
scored on the 1,000 held-out test episodes. Results are cached in
``bench/results/frontier-TASK.json`` and ``ablation-TASK.json``; the plots are
``bench/frontier-TASK.png``; ``bench/RESULTS.md`` is rendered from the caches.

    nice -n 10 python bench/frontier.py [--tasks ...] [--rerun] [--plots-only]
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import copy  # noqa: E402
import math  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))

import report  # noqa: E402

from basil_gp import algorithms, make_toolbox, simplify, unparse  # noqa: E402
from basil_gp.app.config import RunConfig  # noqa: E402
from basil_gp.base.tasks import get_task  # noqa: E402
from basil_gp.search.archive import ArchiveStats  # noqa: E402
from basil_gp.search.evaluator import test_seeds  # noqa: E402

TASKS = report.TASKS
RULE_COUNTS = (1, 2, 3, 4, 5, 6)
# Per task: generations of the fixed budget (population and search episodes are the
# defaults of basil evolve), λ values besides the default, seeds of the grid.
STUDY = {
    "CartPole-v1": dict(generations=30, lambdas=(0.0, 10.0, 50.0), grid_seeds=3),
    "MountainCar-v0": dict(generations=100, lambdas=(0.0, 2.0, 10.0), grid_seeds=3),
    "Acrobot-v1": dict(generations=50, lambdas=(0.0, 1.0, 5.0), grid_seeds=2),
}
ABLATION_SEEDS = 5


class ElitistPopulation:
    """A plain elitist population in the MAP-Elites archive's place: it keeps the ``size``
    fittest distinct policies it has been offered (truncation selection over old elites
    and the new population, a (μ + λ) scheme), with no descriptor and no cells.

    It answers what :func:`basil_gp.search.algorithms.basil` and ``select_final`` ask of an
    archive (``update``, ``best_elite``, ``top``, ``len``, ``stats``), so the loop is the
    same.
    A policy offered again after re-evaluation replaces its old entry, as in the archive.
    """

    def __init__(self, size: int):
        self.size = int(size)
        self._elites: list = []

    def update(self, individuals) -> int:
        pool = {elite.key(): elite for elite in self._elites}
        fresh = set()
        for individual in individuals:
            key = individual.key()
            old = pool.get(key)
            if old is None or individual.n_episodes >= old.n_episodes:
                if old is None:
                    fresh.add(key)
                pool[key] = copy.deepcopy(individual)
        ranked = sorted(
            enumerate(pool.values()), key=lambda item: (-item[1].fitness.values[0], item[0])
        )
        self._elites = [elite for _, elite in ranked[: self.size]]
        return sum(elite.key() in fresh for elite in self._elites)

    @property
    def best_elite(self):
        return self._elites[0] if self._elites else None

    def top(self, k: int) -> list:
        return self._elites[: max(k, 0)]

    def __len__(self) -> int:
        return len(self._elites)

    def __iter__(self):
        return iter(self._elites)

    @property
    def stats(self) -> ArchiveStats:
        """Count, best and mean fitness; no grid, so no coverage or QD score (``nan``)."""
        values = np.array([e.fitness.values[0] for e in self._elites], dtype=float)
        if values.size == 0:
            return ArchiveStats(0, math.nan, math.nan, math.nan, math.nan, math.nan)
        return ArchiveStats(
            int(values.size), math.nan, math.nan, math.nan, values.max(), values.mean()
        )


def run(
    task: str,
    seed: int,
    generations: int,
    *,
    elitist: bool = False,
    test_elites: bool = False,
    **settings,
) -> dict:
    """One fixed-budget run of the BASIL loop; ``settings`` are RunConfig keys (``rules``,
    ``lam``, ...). Returns the reported policy's held-out figures as plain data."""
    config = RunConfig(env=task, seed=seed, generations=generations, **settings).with_defaults()
    config.check()
    spec = get_task(task)
    cpu = time.process_time()
    toolbox = make_toolbox(spec, seed=seed, **config.toolbox_settings())
    population = toolbox.population(n=config.population)
    container = ElitistPopulation(config.n_elites()) if elitist else toolbox.archive()
    container, logbook = algorithms.basil(
        population,
        toolbox,
        container,
        ngen=generations,
        cxpb=config.cxpb,
        mutpb=config.mutpb,
        n_elites=config.n_elites(),
        verbose=False,
        target=math.inf,  # no early stop: every run gets the whole budget
        patience=None,
    )
    chosen = algorithms.select_final(container, toolbox)
    best = simplify(chosen, spec)  # finite observations: failed rules imply their complement
    seeds = test_seeds(1000)
    returns = toolbox.evaluator.returns([best], seeds)[0][0]
    threshold = spec.reward_threshold
    solved = [r["gen"] for r in logbook if threshold is not None and r["val"] >= threshold]
    result = {
        "seed": seed,
        "test_mean": float(returns.mean()),
        "test_std": float(returns.std()),
        "rules": best.n_rules,
        "predicates": best.complexity,
        "evolved_rules": chosen.n_rules,  # before simplify
        "evolved_predicates": chosen.complexity,
        "policy": unparse(best, spec, names=True),
        "first_solved": solved[0] if solved else None,
        "elites": len(container),
    }
    if test_elites:  # every elite of the archive on the test episodes
        elites = [elite for _, elite in container.items()]
        elite_returns = toolbox.evaluator.returns(elites, seeds)[0].mean(axis=1)
        result["archive"] = [
            {"rules": e.n_rules, "predicates": e.complexity, "test_mean": float(m)}
            for e, m in zip(elites, elite_returns)
        ]
    result["cpu_time"] = time.process_time() - cpu
    return result


def _print(label: str, r: dict) -> None:
    print(
        f"  {label:28s} seed {r['seed']}: test {r['test_mean']:8.2f}  rules {r['rules']} "
        f"predicates {r['predicates']:2d}  cpu {r['cpu_time']:6.1f} s",
        flush=True,
    )


def study(task: str) -> tuple[dict, dict]:
    """The frontier grid and the archive-vs-elitist ablation of one task."""
    plan = STUDY[task]
    gens = plan["generations"]
    defaults = report.basil_defaults(task)["toolbox"]
    lam0, max_rules = defaults["lam"], defaults["max_rules"]
    budget = {
        "generations": gens,
        "population": RunConfig(env=task).with_defaults().population,
        "episodes": defaults["episodes"],
    }

    archive_runs, elitist_runs = [], []
    for seed in range(ABLATION_SEEDS):
        archive_runs.append(run(task, seed, gens, test_elites=True))
        _print(f"archive (λ={lam0:g}, ≤{max_rules} rules)", archive_runs[-1])
        elitist_runs.append(run(task, seed, gens, elitist=True))
        _print("elitist population", elitist_runs[-1])
    ablation = {
        "task": task,
        "budget": budget,
        "defaults": defaults,
        "archive_bins": report.basil_defaults(task)["archive_bins"],
        "archive": archive_runs,
        "elitist": elitist_runs,
        **report.provenance(),
    }

    seeds = list(range(plan["grid_seeds"]))
    grid = []
    for k in RULE_COUNTS:
        runs = [run(task, s, gens, rules=k) for s in seeds]
        for r in runs:
            _print(f"exactly {k} rules", r)
        grid.append({"kind": "rules", "value": k, "lam": lam0, "runs": runs})
    for lam in sorted({*plan["lambdas"], lam0}):
        if lam == lam0:  # the ablation's archive runs are exactly these
            runs = [r for r in archive_runs if r["seed"] in seeds]
        else:
            runs = [run(task, s, gens, lam=lam) for s in seeds]
            for r in runs:
                _print(f"λ = {lam:g}", r)
        grid.append({"kind": "lambda", "value": lam, "max_rules": max_rules, "runs": runs})
    frontier = {"task": task, "budget": budget, "defaults": defaults, "seeds": seeds}
    frontier["archive_bins"] = report.basil_defaults(task)["archive_bins"]
    return frontier | {"grid": grid} | report.provenance(), ablation


# -- the plot -------------------------------------------------------------------------------


def plot(task: str, path: Path) -> None:
    """Held-out return against predicates: exact rule counts, λ values, the archive of
    one default run, and the paper's printed policy beside its claim."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    data = report.load(f"frontier-{task}")
    ablation = report.load(f"ablation-{task}")
    paper = report.load(f"paper-{task}")
    spec = get_task(task)
    fig, ax = plt.subplots(figsize=(9.5, 4.6), dpi=110)

    if ablation is not None and ablation["archive"][0].get("archive"):
        elites = ablation["archive"][0]["archive"]
        ax.scatter(
            [e["predicates"] for e in elites],
            [e["test_mean"] for e in elites],
            s=14,
            color="0.75",
            label="archive elites of one default run\n(seed 0; lower ones off the axis)",
            zorder=1,
        )
        front = _pareto([(e["predicates"], e["test_mean"]) for e in elites])
        ax.step(*zip(*front), where="post", color="0.55", linewidth=1, zorder=1)

    # The y-axis spans the grid, the paper's points and the threshold; archive elites far
    # below (policies that never swing up, never reach the flag) fall off the axis.
    span = [r["test_mean"] for p in data["grid"] for r in p["runs"]]
    if paper is not None:
        span += [paper["test_mean"], float(report.PAPER_CLAIMS[task]["basil"][0].replace("−", "-"))]
    if spec.reward_threshold is not None:
        span.append(spec.reward_threshold)
    low, high = min(span), max(span)
    margin = max(0.15 * (high - low), 2.0)
    ax.set_ylim(low - margin, high + margin)

    series = (("rules", "tab:blue", "o", -0.06), ("lambda", "tab:orange", "s", 0.06))
    for kind, colour, marker, shift in series:
        points = [p for p in data["grid"] if p["kind"] == kind]
        xs = [statistics.median(r["predicates"] for r in p["runs"]) + shift for p in points]
        ys = [statistics.median(r["test_mean"] for r in p["runs"]) for p in points]
        lo = [y - min(r["test_mean"] for r in p["runs"]) for p, y in zip(points, ys)]
        hi = [max(r["test_mean"] for r in p["runs"]) - y for p, y in zip(points, ys)]
        label = "exactly k rules (default λ)" if kind == "rules" else "λ (default rule bound)"
        ax.errorbar(
            xs, ys, yerr=[lo, hi], fmt=marker, color=colour, capsize=3, label=label, zorder=3
        )
        labels: dict[tuple, list[str]] = {}  # one label for points that (nearly) coincide
        quantum = max(1.0, (max(ys) - min(ys)) / 40)
        for p, x, y in zip(points, xs, ys):
            key = (round(x, 2), round(y / quantum))
            labels.setdefault(key, [x, y]).append(f"{p['value']:g}")
        for x, y, *values in labels.values():
            name = "k" if kind == "rules" else "λ"
            text = f"{name}={values[0]}" if len(values) == 1 else f"{name}∈{{{', '.join(values)}}}"
            offset = (-6, 6) if kind == "rules" else (6, -12)
            ax.annotate(text, (x, y), textcoords="offset points", xytext=offset, fontsize=8,
                        color=colour, ha="right" if kind == "rules" else "left")

    if paper is not None:
        claim = float(report.PAPER_CLAIMS[task]["basil"][0].replace("−", "-"))
        ax.scatter([paper["predicates"]], [claim], marker="*", s=120, color="tab:red",
                   label="the paper's claim for its policy", zorder=4)
        ax.scatter([paper["predicates"]], [paper["test_mean"]], marker="*", s=120,
                   facecolor="none", edgecolor="tab:red",
                   label="its printed policy, held-out", zorder=4)
    if spec.reward_threshold is not None:
        ax.axhline(spec.reward_threshold, color="tab:green", linestyle=":", linewidth=1,
                   label=f"reward threshold ({spec.reward_threshold:g})")
    ax.xaxis.set_major_locator(matplotlib.ticker.MaxNLocator(integer=True))
    ax.set_xlabel("predicates of the reported policy (median over seeds)")
    ax.set_ylabel("held-out return, 1,000 episodes (median, min–max)")
    ax.set_title(f"{task}: performance against complexity")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def _pareto(points: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """The best return reached with at most x predicates, for each x present."""
    front, best = [], -math.inf
    for x in sorted({p[0] for p in points}):
        best = max(best, max(y for px, y in points if px == x))
        front.append((x, best))
    return front


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--tasks", nargs="+", default=list(TASKS), choices=TASKS)
    parser.add_argument("--rerun", action="store_true", help="ignore cached results")
    parser.add_argument("--plots-only", action="store_true", help="redraw from the caches")
    args = parser.parse_args()
    print(f"command: {report.command()}")
    print(f"machine: {report.machine_line()}")
    for task in args.tasks:
        cached = report.load(f"frontier-{task}") and report.load(f"ablation-{task}")
        if cached and not report.same_study_defaults(cached, task):
            print(
                f"warning: bench/results/frontier-{task}.json was made with other defaults "
                f"than basil_gp's current ones; rerun it with "
                f"'python bench/frontier.py --rerun --tasks {task}'",
                file=sys.stderr,
            )
        if not args.plots_only and (args.rerun or not cached):
            cpu = time.process_time()
            print(f"{task}: {STUDY[task]}", flush=True)
            frontier, ablation = study(task)
            report.save(f"frontier-{task}", frontier)
            report.save(f"ablation-{task}", ablation)
            print(f"{task}: {time.process_time() - cpu:.0f} s CPU", flush=True)
        if report.load(f"frontier-{task}") is not None:
            plot(task, report.BENCH / f"frontier-{task}.png")
    path = report.write_results()
    print(f"written: {path}")


if __name__ == "__main__":
    main()
