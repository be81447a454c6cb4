"""Scaling: generations per second of BASIL on 1 process, a local pool and a Dask cluster.

Not a test. Runs the same evolution (same seed) in process, on a ``ProcessPoolMap`` and on
a local Dask cluster of N single-threaded workers, checks that every run ends with the
same archive, and prints generations per second and the parallel efficiency
(speed-up / workers) against the in-process run.

Run it with NumPy's core-type override unset, in that command alone::

    env -u OPENBLAS_CORETYPE python bench/scaling.py
    env -u OPENBLAS_CORETYPE python bench/scaling.py --env CartPole-v1 --generations 5
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import platform
import shlex
import statistics
import sys
import time


def machine() -> str:
    """CPU model, cores and the versions that matter, one item a line."""
    import dask
    import gymnasium
    import numpy

    model = platform.processor() or "unknown"
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            model = next(line.split(":", 1)[1].strip() for line in f if "model name" in line)
    except (OSError, StopIteration):
        pass
    usable = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return "\n".join(
        [
            f"cpu       {model}",
            f"cores     {os.cpu_count()} ({usable} usable by this process)",
            f"python    {platform.python_version()} ({platform.platform()})",
            f"numpy     {numpy.__version__}",
            f"gymnasium {gymnasium.__version__}",
            f"dask      {dask.__version__}",
            f"load      {_load()} (1-min load average; other jobs share these cores)",
        ]
    )


def _load() -> str:
    return f"{os.getloadavg()[0]:.2f}" if hasattr(os, "getloadavg") else "unknown"


def cpu_seconds() -> float:
    """CPU time (user + system) of this process and every process below it, now."""
    import psutil

    total = 0.0
    me = psutil.Process()
    for proc in [me, *me.children(recursive=True)]:
        try:
            times = proc.cpu_times()
        except psutil.Error:  # ended meanwhile
            continue
        total += times.user + times.system
    return total


def run(args, map_like, chunk_size: int):
    """One evolution; returns (archive, seconds of each generation, CPU seconds a gen)."""
    import basil_gp as bg

    tb = bg.make_toolbox(
        args.env, seed=args.seed, map=map_like, chunk_size=chunk_size, episodes=args.episodes
    )
    population = tb.population(n=args.population)
    cpu = cpu_seconds()
    stamps = [time.perf_counter()]

    def stamp(gen, population, archive, logbook):
        stamps.append(time.perf_counter())

    archive, _ = bg.algorithms.basil(
        population,
        tb,
        ngen=args.generations,
        cxpb=0.5,
        mutpb=0.9,
        n_elites=max(1, args.population // 4),
        verbose=False,
        target=float("inf"),
        on_generation=stamp,
    )
    cpu = (cpu_seconds() - cpu) / args.generations
    return archive, [b - a for a, b in zip(stamps, stamps[1:])], cpu


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="Acrobot-v1")
    parser.add_argument("--population", type=int, default=200)
    parser.add_argument("--episodes", type=int, default=100, help="episodes per policy")
    parser.add_argument("--generations", type=int, default=4)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--no-dask", action="store_true", help="skip the Dask cluster")
    args = parser.parse_args(argv)

    from basil_gp.engine.parallel import DaskMap, ProcessPoolMap, chunk_size_for

    print("command  ", shlex.join([sys.executable, *sys.argv]))
    print(machine())
    print(
        f"setting   {args.env}, population {args.population}, {args.episodes} episodes per "
        f"policy, {args.generations} generations, seed {args.seed}"
    )
    chunk = chunk_size_for(args.population, args.workers)
    print(f"chunks    in process: one of {args.population}; parallel: chunk_size {chunk}\n")

    rows = []
    reference, times, cpu = run(args, map, 0)
    rows.append(("in process (1 worker)", 1, times, cpu))

    for workers in sorted({1, args.workers}):
        with ProcessPoolMap(workers) as pool:
            pool(abs, range(workers))  # start the processes outside the timing
            archive, times, cpu = run(args, pool, chunk_size_for(args.population, workers))
        rows.append((f"process pool, {workers} worker(s)", workers, times, cpu))
        assert archive == reference, f"process pool of {workers}: archive differs"

    if not args.no_dask:
        from distributed import Client, LocalCluster

        with (
            LocalCluster(
                n_workers=args.workers,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
                silence_logs=logging.ERROR,
            ) as cluster,
            Client(cluster) as client,
        ):
            client.wait_for_workers(args.workers)
            dmap = DaskMap(client)
            client.run(importlib.import_module, "basil_gp.engine")  # as the pool's start does
            archive, times, cpu = run(args, dmap, chunk)
        rows.append((f"dask LocalCluster, {args.workers} worker(s)", args.workers, times, cpu))
        assert archive == reference, "dask: archive differs"

    base, base_cpu = 1.0 / statistics.median(rows[0][2]), rows[0][3]
    print(
        f"{'map':34} {'s/gen':>6} {'gen/s':>6} {'speed-up':>8} {'efficiency':>10}  "
        f"{'CPU s/gen':>9} {'CPU vs 1':>8}"
    )
    for name, workers, times, cpu in rows:
        median = statistics.median(times)
        speed = 1.0 / median
        print(
            f"{name:34} {median:6.2f} {speed:6.3f} {speed / base:8.2f} "
            f"{speed / base / workers:10.0%}  {cpu:9.2f} {cpu / base_cpu:8.2f}"
        )
    print(
        "(s/gen: median wall time of a generation; CPU s/gen: CPU time of this process and\n"
        " its workers a generation, so CPU vs 1 is the work parallelism adds, whatever the load)"
    )
    print("\nseconds of each generation")
    for name, _, times, _ in rows:
        print(f"{name:36} " + " ".join(f"{t:6.2f}" for t in times))
    print(f"load      {_load()} at the end")
    print("\nevery run ended with the same archive (==) as the in-process run")
    return 0


if __name__ == "__main__":
    sys.exit(main())
