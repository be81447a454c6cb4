"""Map adapters: the same archive on one process, a local pool and a Dask cluster."""

from __future__ import annotations

import builtins
import logging
import os
import pickle
import sys
from pathlib import Path

import cloudpickle
import dask
import numpy as np
import pytest
from distributed import Client, LocalCluster

import basil_gp as bg
from basil_gp.engine.parallel import (
    DaskMap,
    MissingExtraError,
    ProcessPoolMap,
    WorkerError,
    chunk_size_for,
    make_map,
    n_workers,
)
from basil_gp.search.evaluator import Evaluator, search_seeds

TASK, SEED, POPULATION, GENERATIONS = "CartPole-v1", 3, 40, 5

# The helpers below travel to Dask's workers by value, not as an import of this file.
cloudpickle.register_pickle_by_value(sys.modules[__name__])


def evolve(map=None, chunk_size: int = 0, on_generation=None):
    """A short BASIL run that goes through all its generations."""
    tb = bg.make_toolbox(TASK, seed=SEED, map=map, chunk_size=chunk_size)
    return bg.algorithms.basil(
        tb.population(n=POPULATION),
        tb,
        ngen=GENERATIONS,
        cxpb=0.5,
        mutpb=0.5,
        n_elites=10,
        verbose=False,
        target=float("inf"),
        on_generation=on_generation,
    )


def same_run(result, reference) -> bool:
    (archive, log), (ref_archive, ref_log) = result, reference
    return archive == ref_archive and list(log) == list(ref_log) and len(log) == GENERATIONS


@pytest.fixture(scope="module")
def reference():
    return evolve()


@pytest.fixture(scope="module")
def cluster():
    # One death of a worker is forgiven per task, a second one fails it: keeps the
    # "workers keep dying" case short.
    with dask.config.set({"distributed.scheduler.allowed-failures": 1}):
        with LocalCluster(
            n_workers=2,
            processes=True,
            threads_per_worker=1,
            dashboard_address=None,
            silence_logs=logging.CRITICAL,
        ) as local:
            yield local


@pytest.fixture
def client(cluster):
    with Client(cluster, set_as_default=False) as c:
        c.wait_for_workers(2, timeout=60)
        yield c


class DieOnce:
    """``func``, except that the first call after ``folder/armed`` exists kills its process."""

    def __init__(self, func, folder: str):
        self.func, self.folder = func, folder

    def __call__(self, job):
        if os.path.exists(os.path.join(self.folder, "armed")):
            try:
                fd = os.open(os.path.join(self.folder, "fired"), os.O_CREAT | os.O_EXCL)
            except FileExistsError:
                pass
            else:
                os.close(fd)
                os._exit(1)
        return self.func(job)


class KillingMap:
    """A map that runs every chunk through :class:`DieOnce`."""

    def __init__(self, inner, folder: Path):
        self.inner, self.folder = inner, str(folder)

    def __call__(self, func, jobs):
        return self.inner(DieOnce(func, self.folder), jobs)


# --- results do not depend on the split ----------------------------------------------


def test_returns_do_not_depend_on_chunking_or_batch_size():
    tb = bg.make_toolbox(TASK, seed=SEED)
    pop = tb.population(n=23)
    seeds = search_seeds(SEED, 1, 7)
    whole, behaviour = Evaluator(TASK, behaviour=True).returns(pop, seeds)
    for chunk_size, max_batch in [(1, None), (5, None), (0, 16), (7, 3)]:
        evaluator = Evaluator(TASK, behaviour=True, chunk_size=chunk_size, max_batch=max_batch)
        split, split_behaviour = evaluator.returns(pop, seeds)
        assert split.dtype == whole.dtype and np.array_equal(split, whole), chunk_size
        assert np.array_equal(split_behaviour, behaviour), chunk_size  # bit for bit


def test_chunked_single_process_run_is_the_same_run(reference):
    assert same_run(evolve(chunk_size=7), reference)


# --- the local process pool -----------------------------------------------------------


def test_process_pool_gives_the_same_archive(reference):
    with ProcessPoolMap(2) as pool:
        assert same_run(evolve(pool, chunk_size_for(POPULATION, pool.workers)), reference)
        assert pool(abs, iter([-1, 2, -3])) == [1, 2, 3]  # any iterable, results in order


def test_the_steps_counted_are_the_same_on_any_number_of_workers():
    def steps(map):
        tb = bg.make_toolbox(TASK, seed=SEED, map=map, backend="gymnasium", episodes=2,
                             chunk_size=3, jobs=4, validation_episodes=10, iterate_every=1,
                             branch_points=4)
        _, log = bg.algorithms.basil(tb.population(n=8), tb, ngen=2, cxpb=0.5, mutpb=0.5,
                                     verbose=False, target=float("inf"), step_budget=10**9)
        return log.select("steps")

    alone = steps(None)
    with ProcessPoolMap(2) as pool:
        assert steps(pool) == alone and alone[0] > 0


def test_process_pool_dead_worker_is_a_worker_error():
    with ProcessPoolMap(2) as pool:
        with pytest.raises(WorkerError, match="died.*resumed from its last checkpoint"):
            pool(os._exit, [1, 1])
        assert pool(abs, [-4]) == [4]  # a new pool starts on the next call


def test_process_pool_passes_errors_of_the_function_through():
    with ProcessPoolMap(1) as pool, pytest.raises(TypeError):
        pool(abs, ["not a number"])


def test_process_pool_pickles_as_its_settings_and_closes_twice():
    pool = ProcessPoolMap(3, context="forkserver")
    copy = pickle.loads(pickle.dumps(pool))
    assert (copy.workers, copy.context) == (3, "forkserver")
    pool.close()
    pool.close()
    with pytest.raises(bg.ConfigError, match="workers must be an integer >= 1"):
        ProcessPoolMap(0)


# --- Dask -----------------------------------------------------------------------------


def test_dask_gives_the_same_archive(reference, client):
    dmap = DaskMap(client)
    assert dmap.workers == 2
    assert same_run(evolve(dmap, chunk_size_for(POPULATION, dmap.workers)), reference)


def test_dask_worker_killed_mid_run_gives_the_same_archive(reference, client, tmp_path):
    def arm_after_second_generation(gen, population, archive, logbook):
        if gen == 2:
            (tmp_path / "armed").touch()

    before = set(client.run(os.getpid).values())
    killing = KillingMap(DaskMap(client), tmp_path)
    result = evolve(killing, chunk_size=5, on_generation=arm_after_second_generation)
    assert (tmp_path / "fired").exists()  # a chunk of generation 3 killed its worker
    assert same_run(result, reference)
    client.wait_for_workers(2, timeout=60)
    assert len(before - set(client.run(os.getpid).values())) == 1  # and it was replaced


def test_dask_workers_that_keep_dying_is_a_worker_error(client):
    with pytest.raises(WorkerError, match="kept dying.*resumed from its last checkpoint"):
        DaskMap(client, retries=0)(os._exit, [1])


def test_dask_from_an_address_owns_and_closes_its_client(cluster):
    with make_map(dask=cluster.scheduler_address) as dmap:
        assert isinstance(dmap, DaskMap)
        assert dmap(len, [[1], [1, 2]]) == [1, 2]
    assert dmap.client.status == "closed"


def test_missing_dask_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)
    with pytest.raises(MissingExtraError, match=r'pip install "basil-gp\[dask\]"'):
        DaskMap("tcp://127.0.0.1:8786")


def test_one_missing_extra_error_for_every_extra():
    """Catching the class of one extra catches the others: there is only one."""
    from basil_gp.app import render

    assert render.MissingExtraError is MissingExtraError is bg.MissingExtraError
    assert issubclass(MissingExtraError, ImportError)
    assert issubclass(MissingExtraError, bg.BasilError)


@pytest.mark.parametrize("bad", [0, -1, True, 1.5, "2", None])
def test_worker_counts_are_whole_numbers_of_at_least_one(bad):
    with pytest.raises(bg.ConfigError, match=r"workers must be an integer >= 1, got "):
        ProcessPoolMap(bad)
    with pytest.raises(bg.ConfigError, match=r"workers must be an integer >= 1, got "):
        chunk_size_for(200, bad)
    assert chunk_size_for(200, np.int64(2)) == chunk_size_for(200, 2) == 50


# --- helpers for the command line ----------------------------------------------------


def test_make_map_and_n_workers():
    assert make_map() is builtins.map and make_map(1) is builtins.map
    assert n_workers(builtins.map) == 1
    with make_map(3) as pool:
        assert isinstance(pool, ProcessPoolMap) and n_workers(pool) == 3
    with pytest.raises(bg.ConfigError, match="not both"):
        make_map(2, dask="tcp://127.0.0.1:8786")


def test_chunk_size_for():
    assert chunk_size_for(200, 1) == 0
    assert chunk_size_for(200, 2) == 50  # two chunks a worker
    assert chunk_size_for(201, 2) == 51
    assert chunk_size_for(40, 2, chunks_per_worker=4) == 5
    assert chunk_size_for(3, 8) == 1
    assert chunk_size_for(0, 2) == 0
    with pytest.raises(bg.ConfigError):
        chunk_size_for(200, 0)


# --- a cluster that loses its workers or its scheduler --------------------------------


def slow(x):
    import time

    time.sleep(0.3)
    return x


@pytest.fixture
def small_cluster():
    with LocalCluster(n_workers=1, processes=False, threads_per_worker=1, protocol="tcp",
                      dashboard_address=":0", silence_logs=logging.CRITICAL) as local:
        yield local


def test_dask_with_no_worker_stops_within_its_timeout(small_cluster):
    import time

    small_cluster.scale(0)
    with Client(small_cluster, set_as_default=False) as c:
        started = time.monotonic()
        with pytest.raises(WorkerError, match="no worker for 1 s.*resumed from its last"):
            DaskMap(c, timeout=1)(abs, [1, -2])
        assert time.monotonic() - started < 10


def test_dask_last_worker_killed_mid_call_is_a_worker_error(small_cluster):
    import threading
    import time

    with Client(small_cluster, set_as_default=False) as c:
        c.wait_for_workers(1, timeout=30)
        threading.Timer(0.5, small_cluster.scale, [0]).start()
        started = time.monotonic()
        with pytest.raises(WorkerError, match="no worker"):
            DaskMap(c, timeout=1.5)(slow, list(range(20)))
        assert time.monotonic() - started < 15


def test_dask_scheduler_gone_is_one_worker_error():
    import threading
    import time

    local = LocalCluster(n_workers=1, processes=False, threads_per_worker=1, protocol="tcp",
                         dashboard_address=":0", silence_logs=logging.CRITICAL)
    dmap = DaskMap(local.scheduler_address, timeout=2)
    threading.Timer(0.5, local.close).start()
    started = time.monotonic()
    try:
        with pytest.raises(WorkerError, match="lost this generation's chunks|no worker"):
            dmap(slow, list(range(30)))
        assert time.monotonic() - started < 30
    finally:
        dmap.close()
        local.close()


def test_dask_unreachable_scheduler_fails_fast():
    import time

    started = time.monotonic()
    with pytest.raises(WorkerError, match="cannot reach the Dask scheduler"):
        DaskMap("tcp://127.0.0.1:9", timeout=1)
    assert time.monotonic() - started < 15
    with pytest.raises(bg.ConfigError, match="not a Dask scheduler address"):
        DaskMap("not a url")


def test_few_policies_split_their_episodes_over_the_jobs_with_the_same_returns():
    from basil_gp import parse
    from basil_gp.search.evaluator import Evaluator

    policies = [parse("if s[2] > 0 then 1 else 0"), parse("if s[3] > 0 then 1 else 0")]
    seen = []

    def recording_map(func, jobs):
        jobs = list(jobs)
        seen.append([(len(job[1]), len(job[2])) for job in jobs])
        return map(func, jobs)

    one = Evaluator("CartPole-v1").returns(policies, range(10))[0]
    split, _ = Evaluator("CartPole-v1", chunk_size=1, jobs=4).returns(
        policies, range(10), map=recording_map)
    assert np.array_equal(one, split)
    assert seen == [[(1, 5), (1, 5), (1, 5), (1, 5)]]
    # a behaviour is a mean over all of a policy's episodes: those are never split
    Evaluator("CartPole-v1", chunk_size=1, jobs=4).returns(
        policies, range(10), map=recording_map, behaviour=True)
    assert seen[-1] == [(1, 10), (1, 10)]
