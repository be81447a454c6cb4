"""LunarLander-v3 landed by a compact rule list: BASIL on the generic Gymnasium path.

Not a test. Evolves with a local pool of 2 workers (or a local Dask cluster), seeded from
the hand-written policy ``bench/lunarlander_seed.basil`` plus its mutants, and prints:
the command, the machine and its load, one line a generation, the best policy's mean ±
std over 1,000 held-out test episodes (reset seeds 1,000,000 + i), its rules and
predicates, the search wall time and the generations; the hand-written seed is tested
on the same episodes beside it. Target: mean >= 200 with at most 12 rules in
under 30 minutes of search.

    python bench/lunarlander.py                      # the benchmark (about 30 minutes)
    python bench/lunarlander.py --dask               # the same on a 2-worker LocalCluster
    python bench/lunarlander.py --no-seed            # random initial population only
    python bench/lunarlander.py --gif docs/img/lunarlander.gif

The settings are those of ``bench/lunarlander.toml`` (flags here override them); from
the repository root the same search is
``basil evolve LunarLander-v3 --config bench/lunarlander.toml --workers 2``.
"""

from __future__ import annotations

import argparse
import logging
import os
import resource
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))

import machine  # noqa: E402

TASK = "LunarLander-v3"
SETTINGS = HERE / "lunarlander.toml"
TARGET_MEAN, TARGET_RULES, TARGET_SECONDS = 200.0, 12, 30 * 60


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--workers", type=int, default=2, help="local worker processes (2)")
    p.add_argument("--dask", action="store_true", help="a local Dask cluster of --workers")
    p.add_argument("--seed", type=int)
    p.add_argument("--population", type=int)
    p.add_argument("--elites", type=int)
    p.add_argument("--generations", type=int)
    p.add_argument("--episodes", type=int, help="search episodes a generation (task default)")
    p.add_argument("--max-rules", dest="max_rules", type=int, help="(task default)")
    p.add_argument("--max-predicates", dest="max_predicates", type=int, help="(task default)")
    p.add_argument("--lambda", dest="lam", type=float, help="(task default)")
    p.add_argument("--validation-episodes", dest="validation_episodes", type=int)
    p.add_argument("--patience", type=int)
    p.add_argument("--target", type=float, help="stop when the validation mean reaches it")
    p.add_argument("--test-episodes", dest="test_episodes", type=int)
    p.add_argument("--init", help="seed policy file (bench/lunarlander_seed.basil)")
    p.add_argument("--no-seed", dest="no_seed", action="store_true", help="random start")
    p.add_argument("--out", type=Path, help="run directory (a temporary one)")
    p.add_argument("--gif", type=Path, help="also render one landing of the best policy")
    return p.parse_args(argv)


def load() -> str:
    one, five, fifteen = os.getloadavg()
    return f"load average {one:.2f} {five:.2f} {fifteen:.2f} on {os.cpu_count()} cores"


def cpu_seconds() -> float:
    """User + system CPU time of this process and every process below it, now."""
    try:
        import psutil
    except ImportError:  # finished children only
        own = resource.getrusage(resource.RUSAGE_SELF)
        children = resource.getrusage(resource.RUSAGE_CHILDREN)
        return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime
    me = psutil.Process()
    total = 0.0
    for proc in [me, *me.children(recursive=True)]:
        try:
            times = proc.cpu_times()
        except psutil.Error:
            continue
        total += times.user + times.system
    return total


def make_work_map(args):
    if args.dask:
        from distributed import Client, LocalCluster

        from basil_gp.engine.parallel import DaskMap

        cluster = LocalCluster(
            n_workers=args.workers, threads_per_worker=1, processes=True,
            dashboard_address=None, silence_logs=logging.ERROR,
        )
        client = Client(cluster)
        client.wait_for_workers(args.workers)  # chunk sizes follow the workers at start
        return DaskMap(client), lambda: (client.close(), cluster.close())
    from basil_gp.engine.parallel import ProcessPoolMap

    pool = ProcessPoolMap(args.workers)
    return pool, pool.close


def progress_line(gen, record, archive, started, cpu: dict) -> None:
    cpu["search"] = cpu_seconds() - cpu["start"]
    print(
        f"  gen {gen:3d}  best fitness {record['best']:7.2f}  return {record['return']:7.2f}  "
        f"val {record['val']:7.2f}  rules {record['rules']:2d}  predicates "
        f"{record['predicates']:2d}  archive {len(archive):3d}  "
        f"{time.perf_counter() - started:6.0f} s  cpu {cpu['search']:6.0f} s",
        flush=True,
    )


def main(argv=None) -> int:
    args = parse_args(argv)
    from basil_gp import evaluate, parse, unparse
    from basil_gp.app.config import RunConfig, load_toml
    from basil_gp.app.run import evolve
    from basil_gp.base.tasks import get_task
    from basil_gp.search.evaluator import test_seeds
    from basil_gp.search.toolbox import task_defaults

    spec = get_task(TASK)  # fails here, with the extra to install, without Box2D
    settings = load_toml(SETTINGS)
    settings["init"] = [str(ROOT / path) for path in settings.get("init", [])]
    flags = ("seed", "population", "elites", "generations", "episodes", "max_rules",
             "max_predicates", "lam", "validation_episodes", "patience", "target",
             "test_episodes")
    settings.update({k: getattr(args, k) for k in flags if getattr(args, k) is not None})
    if args.init is not None:
        settings["init"] = [args.init]
    if args.no_seed:
        settings["init"] = []
    config = RunConfig(env=TASK, **{**settings, "workers": args.workers})
    config.check()
    defaults = task_defaults(spec)
    chosen = {k: v for k, v in config.toolbox_settings().items() if v is not None}
    shown = {**{k: defaults[k] for k in ("max_rules", "max_predicates", "lam", "episodes",
                                         "validation_episodes")}, **chosen}
    print(f"command: {machine.command()}")
    print(f"machine: {machine.describe()}")
    print(f"load at start: {load()}")
    where = f"a {args.workers}-worker Dask LocalCluster" if args.dask else (
        f"a {args.workers}-process pool")
    print(f"settings: population {config.population}, elites {config.n_elites()}, "
          f"generations <= {config.generations}, "
          + ", ".join(f"{k} {v}" for k, v in sorted(shown.items()) if k != "descriptor")
          + f", descriptor {config.descriptor}, seed {config.seed}; evaluation on {where}")
    seeds_text = ", ".join(str(Path(p).relative_to(ROOT)) if Path(p).is_relative_to(ROOT)
                           else p for p in config.init)
    print("initial population: "
          + (f"{seeds_text} + mutants + random policies" if config.init else "random"))

    work_map, close = make_work_map(args)
    tmp = tempfile.TemporaryDirectory() if args.out is None else None
    out = args.out or Path(tmp.name) / "run"
    started = time.perf_counter()
    cpu = {"start": cpu_seconds(), "search": 0.0}
    try:
        result = evolve(
            config, out, map=work_map,
            progress=lambda g, r, a: progress_line(g, r, a, started, cpu),
        )
        hand = [parse(Path(p).read_text(encoding="utf-8"), task=spec) for p in config.init]
        hand_returns = evaluate(hand, spec, seeds=test_seeds(config.test_episodes))
    finally:
        close()
    total = time.perf_counter() - started
    print(f"load at end: {load()}")

    best = result.best
    print()
    print(f"best policy ({best.n_rules} rules, {best.complexity} predicates):")
    print()
    print("    " + unparse(best, spec, names=True).rstrip().replace("\n", "\n    "))
    print()
    n_test = len(result.test_returns)
    print(f"held-out test   {result.test_mean:.2f} ± {result.test_std:.2f} over {n_test} "
          f"episodes (reset seeds 1000000+); landed ≥ 200 in "
          f"{(result.test_returns >= 200).mean():.0%} of them")
    for policy, returns in zip(hand, hand_returns):
        print(f"hand-written seed alone, same episodes: {returns.mean():.2f} ± "
              f"{returns.std():.2f} ({policy.n_rules} rules, {policy.complexity} predicates)")
    n_val = config.validation_episodes or defaults["validation_episodes"]
    print(f"validation      {best.validation:.2f} ({n_val} episodes, seeds 500000+)")
    print(f"search          {result.generations} generations in {result.wall_time:.0f} s "
          f"({result.wall_time / 60:.1f} min, final test excluded); {cpu['search']:.0f} CPU "
          f"seconds in all processes (on average {cpu['search'] / result.wall_time:.2f} of the "
          f"{os.cpu_count()} cores)")
    print(f"whole benchmark {total:.0f} s wall with the final tests")
    met = (result.test_mean >= TARGET_MEAN and best.n_rules <= TARGET_RULES
           and result.wall_time <= TARGET_SECONDS)
    print(f"target          mean ≥ {TARGET_MEAN:g}, ≤ {TARGET_RULES} rules, ≤ "
          f"{TARGET_SECONDS // 60} min: {'met' if met else 'NOT met'}")
    if args.out is not None:
        print(f"run directory   {out}/")
    if args.gif is not None:
        from basil_gp.app.render import render_gif

        seeds = test_seeds(n_test)
        landed = [int(s) for s, r in zip(seeds, result.test_returns) if r >= 200]
        gif_seed = landed[0] if landed else int(seeds[0])
        trace = render_gif(best, spec, args.gif, seed=gif_seed)
        print(f"gif             {args.gif}: reset seed {gif_seed}, {len(trace.steps)} steps, "
              f"return {trace.episode_return:.1f}")
    if tmp is not None:
        tmp.cleanup()
    return 0


if __name__ == "__main__":
    sys.exit(main())
