"""``map`` adapters that spread evaluation chunks over processes or a Dask cluster.

The toolbox evaluates a generation through ``toolbox.map(rollout_chunk, jobs)``: each job
is a chunk of plain policies with the generation's episode seeds. Seeds are drawn in the
main process and belong to episodes, and every episode's return is computed on its own,
so a run gives the same archive, bit for bit, on one process, a local pool or a cluster.

Example:
    >>> import basil_gp as bg
    >>> from basil_gp.engine.parallel import ProcessPoolMap, chunk_size_for
    >>> with ProcessPoolMap(2) as pool:  # doctest: +SKIP
    ...     tb = bg.make_toolbox("CartPole-v1", seed=0, map=pool,
    ...                          chunk_size=chunk_size_for(200, pool.workers))
    ...     archive, log = bg.algorithms.basil(tb.population(n=200), tb,
    ...                                        ngen=50, cxpb=0.5, mutpb=0.5, n_elites=50)
"""

from __future__ import annotations

import builtins
import math
import multiprocessing
import re
import time
from collections.abc import Callable, Iterable
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from ..base.checks import check_int
from ..base.errors import BasilError, ConfigError, MissingExtraError

__all__ = [
    "DaskMap",
    "MissingExtraError",
    "ProcessPoolMap",
    "WorkerError",
    "chunk_size_for",
    "make_map",
    "n_workers",
]

# Each chunk pays a fixed cost (~70 ms on Acrobot-v1, 100 episodes, vs ~17 ms a policy):
# two chunks a worker balance the load without paying it often.
CHUNKS_PER_WORKER = 2
RESUME_HINT = "the run can be resumed from its last checkpoint"
# Seconds to wait for a Dask scheduler on connecting, and for a worker while none is left.
DASK_TIMEOUT = 30.0


class WorkerError(BasilError, RuntimeError):
    """A worker process died (killed, out of memory, crashed) and its work is lost.

    Example:
        >>> import os
        >>> with ProcessPoolMap(1) as pool:
        ...     try:
        ...         pool(os._exit, [1])  # the worker exits at once, without a result
        ...     except WorkerError as err:
        ...         print(str(err).split(" (")[0])
        a worker process of the pool of 1 died before it finished its chunk
    """


class ProcessPoolMap:
    """A local pool of worker processes, called like ``map(func, iterable)``.

    Results come back as a list, in the order of ``iterable``. Workers are started with
    ``spawn`` (no ``fork`` of a process that holds NumPy's threads), on the first call,
    and kept for the next ones. ``func`` and the items must pickle: module-level
    functions and plain data, such as :func:`basil_gp.search.evaluator.rollout_chunk` and its
    jobs. A worker that dies raises :class:`WorkerError`; the next call starts a new
    pool. Close the pool with :meth:`close` or a ``with`` block. As with any ``spawn``
    pool, a script that uses it must guard its entry point (``if __name__ == "__main__":``).

    Args:
        workers: the number of processes (at least 1).
        context: the :mod:`multiprocessing` start method, ``"spawn"`` or ``"forkserver"``.

    Example:
        >>> with ProcessPoolMap(2) as pool:
        ...     pool(abs, [-1, 2, -3])
        [1, 2, 3]
    """

    def __init__(self, workers: int, *, context: str = "spawn"):
        workers = check_int(workers, "workers", error=ConfigError)
        if context not in ("spawn", "forkserver"):
            raise ConfigError(f"context must be 'spawn' or 'forkserver', got {context!r}")
        self.workers = workers
        self.context = context
        self._executor: ProcessPoolExecutor | None = None

    def __call__(self, func: Callable, iterable: Iterable) -> list:
        """``[func(x) for x in iterable]``, computed in the worker processes."""
        executor = self._start()
        try:
            return list(executor.map(func, iterable))
        except BrokenProcessPool as exc:
            # wait for the pool's manager thread, which is ending the pool: one left
            # running when the interpreter exits races concurrent.futures' exit hook,
            # which then prints a traceback (a write to a pipe the thread just closed)
            self._discard(wait=True)
            raise WorkerError(
                f"a worker process of the pool of {self.workers} died before it finished its "
                f"chunk (it was killed, ran out of memory or crashed: {exc}); this "
                f"generation's results are lost and {RESUME_HINT}"
            ) from exc
        except (KeyboardInterrupt, SystemExit):  # stop the workers rather than wait
            self._discard(wait=False)
            raise

    def close(self) -> None:
        """Stop the worker processes (waits for running chunks); safe to call twice."""
        if self._executor is not None:
            self._executor.shutdown(wait=True, cancel_futures=True)
            self._executor = None

    def __enter__(self) -> ProcessPoolMap:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def __getstate__(self) -> dict:
        # A copy (a pickled toolbox, a checkpoint) gets the settings, not the processes.
        return {"workers": self.workers, "context": self.context}

    def __setstate__(self, state: dict) -> None:
        self.__init__(state["workers"], context=state["context"])  # type: ignore[misc]

    def __repr__(self) -> str:
        state = "running" if self._executor is not None else "idle"
        return f"ProcessPoolMap(workers={self.workers}, context={self.context!r}, {state})"

    def _start(self) -> ProcessPoolExecutor:
        if self._executor is None:
            self._executor = ProcessPoolExecutor(
                max_workers=self.workers,
                mp_context=multiprocessing.get_context(self.context),
                initializer=_prepare_worker,
            )
        return self._executor

    def _discard(self, *, wait: bool) -> None:
        if self._executor is not None:
            self._executor.shutdown(wait=wait, cancel_futures=True)
            self._executor = None


def _prepare_worker() -> None:
    """Import the engine once, as a worker starts, not inside the first chunk's time."""
    import importlib

    importlib.import_module("basil_gp.engine")


class DaskMap:
    """Evaluation chunks run as tasks of a Dask ``distributed`` cluster.

    Called like ``map(func, iterable)``: submits every item with
    ``client.map(..., pure=False, retries=retries)`` and gathers the results in order.
    When a worker is lost, the scheduler runs its tasks again elsewhere (up to its
    ``distributed.scheduler.allowed-failures``, 3 by default); ``retries`` also re-runs
    a task that raised. A task that still cannot finish raises :class:`WorkerError`.

    A cluster left with no worker for ``timeout`` seconds (the last one killed, say)
    stops the call with :class:`WorkerError`, as does a scheduler that went away.

    Args:
        client_or_address: a ``distributed.Client``, or a scheduler address such as
            ``"tcp://host:8786"`` (a client is then opened, and closed by :meth:`close`).
        retries: automatic retries of a failed task.
        timeout: seconds to wait for the scheduler on connecting, and for a worker while
            none is connected.

    Example:
        >>> from distributed import Client, LocalCluster  # doctest: +SKIP
        >>> with LocalCluster(n_workers=2, threads_per_worker=1) as cluster, \\
        ...         DaskMap(Client(cluster)) as dmap:  # doctest: +SKIP
        ...     dmap(abs, [-1, 2, -3])
        [1, 2, 3]
    """

    def __init__(
        self, client_or_address: Any, *, retries: int = 2, timeout: float = DASK_TIMEOUT
    ):
        distributed = _import_distributed()
        retries = check_int(retries, "retries", minimum=0, error=ConfigError)
        if isinstance(timeout, bool) or not isinstance(timeout, (int, float)) or not (
            0 < timeout < math.inf
        ):
            raise ConfigError(f"timeout must be a number of seconds > 0, got {timeout!r}")
        self.retries, self.timeout = retries, float(timeout)
        if isinstance(client_or_address, str):
            address = check_address(client_or_address)
            try:
                self.client = distributed.Client(
                    address, set_as_default=False, timeout=self.timeout
                )
            except (OSError, TimeoutError) as exc:
                raise WorkerError(
                    f"cannot reach the Dask scheduler at {address} within {self.timeout:g} s "
                    f"({type(exc).__name__}); start one with `dask scheduler` and workers "
                    f"with `dask worker {address} --nthreads 1`"
                ) from None
            self._owns_client = True
        elif isinstance(client_or_address, distributed.Client):
            self.client = client_or_address
            self._owns_client = False
        else:
            raise ConfigError(
                "DaskMap needs a distributed.Client or a scheduler address such as "
                f"'tcp://host:8786', got {type(client_or_address).__name__}"
            )

    @property
    def workers(self) -> int:
        """The threads of the cluster's workers now (at least 1)."""
        return max(1, sum(self.client.nthreads().values()))

    def __call__(self, func: Callable, iterable: Iterable) -> list:
        """``[func(x) for x in iterable]``, computed on the cluster."""
        from distributed import KilledWorker
        from distributed.client import FutureCancelledError
        from distributed.comm import CommClosedError

        # Each item travels boxed, so Dask never reads a job as a task or a key.
        calls = [_Call(func, item) for item in iterable]
        try:
            futures = self.client.map(_run_call, calls, pure=False, retries=self.retries)
        except (OSError, TimeoutError) as exc:
            raise self._lost(exc) from None
        try:
            return self._results(futures)
        except KilledWorker as exc:
            self.client.cancel(futures)
            raise WorkerError(
                f"Dask workers kept dying while running an evaluation chunk ({exc}); the "
                f"scheduler gave up on it, this generation's results are lost and "
                f"{RESUME_HINT}"
            ) from exc
        except (FutureCancelledError, CommClosedError, OSError, TimeoutError) as exc:
            self._cancel(futures)
            raise self._lost(exc) from None
        except BaseException:
            self._cancel(futures)
            raise

    def _results(self, futures: list) -> list:
        """The results of ``futures`` in order; :class:`WorkerError` after ``timeout`` s
        with no worker.

        Each result is fetched with a bounded wait, never by an unbounded
        ``client.gather``: a worker that leaves after its task has finished takes the
        result with it, and the scheduler then queues the task again, for a worker that
        may never come.
        """
        results = []
        alone_since = None
        for future in futures:
            while True:
                try:
                    results.append(future.result(timeout=min(1.0, self.timeout)))
                    break
                except TimeoutError:
                    pass
                if self.client.status in ("closed", "closing"):
                    raise CommClosedErrorLike("the client lost its scheduler")
                if self.client.nthreads():
                    alone_since = None
                    continue
                now = time.monotonic()
                alone_since = alone_since or now
                if now - alone_since >= self.timeout:
                    raise self._no_worker()
        return results

    def _no_worker(self) -> WorkerError:
        return WorkerError(
            f"the Dask cluster has had no worker for {self.timeout:g} s (the last one "
            f"stopped or was killed); start workers with `dask worker "
            f"{self.client.scheduler.address} --nthreads 1` (--dask-timeout sets how "
            f"long to wait); this generation's results are lost and {RESUME_HINT}"
        )

    def _cancel(self, futures: list) -> None:
        try:
            self.client.cancel(futures)
        except Exception:  # noqa: BLE001 - a cluster that is gone has nothing to cancel
            pass

    def _lost(self, exc: BaseException) -> WorkerError:
        return WorkerError(
            f"the Dask cluster lost this generation's chunks ({type(exc).__name__}); check "
            f"that the scheduler is still running; {RESUME_HINT}"
        )

    def close(self) -> None:
        """Close the client if this map opened it (from an address); safe to call twice."""
        if self._owns_client:
            self.client.close()

    def __enter__(self) -> DaskMap:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def __getstate__(self) -> dict:
        return {
            "address": self.client.scheduler.address,
            "retries": self.retries,
            "timeout": self.timeout,
        }

    def __setstate__(self, state: dict) -> None:
        self.__init__(  # type: ignore[misc]
            state["address"], retries=state["retries"], timeout=state["timeout"]
        )

    def __repr__(self) -> str:
        return f"DaskMap({self.client.scheduler.address!r}, retries={self.retries})"


class CommClosedErrorLike(OSError):
    """The client closed under a running call (its scheduler went away)."""


def check_address(address: str) -> str:
    """A scheduler address, checked for its form before any connection is tried.

    Example:
        >>> check_address("tcp://127.0.0.1:8786"), check_address("host:8786")
        ('tcp://127.0.0.1:8786', 'host:8786')
        >>> check_address("not a url")  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        basil_gp.ConfigError: 'not a url' is not a Dask scheduler address; ...
    """
    if not isinstance(address, str) or not _ADDRESS.fullmatch(address):
        raise ConfigError(
            f"{address!r} is not a Dask scheduler address; give one such as "
            "tcp://host:8786 or tls://host:8786"
        )
    return address


_ADDRESS = re.compile(r"((tcp|tls|ws|wss|ucx|inproc)://)?(\[[0-9a-fA-F:.]+\]|[\w.-]+)(:\d{1,5})?/?")


class _Call:
    """One item and the function to apply to it, opaque to Dask's graph parser."""

    __slots__ = ("func", "item")

    def __init__(self, func: Callable, item: Any):
        self.func, self.item = func, item

    def __getstate__(self) -> tuple:
        return self.func, self.item

    def __setstate__(self, state: tuple) -> None:
        self.func, self.item = state


def _run_call(call: _Call) -> Any:
    return call.func(call.item)


def make_map(
    workers: int | None = None, dask: Any = None, *, timeout: float = DASK_TIMEOUT
) -> Callable:
    """The ``map`` for ``--workers N`` or ``--dask ADDRESS``.

    Args:
        workers: local processes; ``None`` or 1 gives the builtin ``map`` (no processes).
        dask: a scheduler address (``"tcp://host:8786"``) or a ``distributed.Client``.
        timeout: the :class:`DaskMap`'s ``timeout``.

    Returns:
        ``builtins.map``, a :class:`ProcessPoolMap` or a :class:`DaskMap`; the last two
        should be closed when the run ends (``close()`` or a ``with`` block).

    Example:
        >>> make_map() is map, make_map(1) is map
        (True, True)
        >>> with make_map(2) as pool:
        ...     pool.workers
        2
    """
    if dask is not None and workers not in (None, 1):
        raise ConfigError(
            "give either workers (a local pool) or dask (a cluster), not both: a Dask "
            "cluster's size is set where its workers are started"
        )
    if dask is not None:
        return DaskMap(dask, timeout=timeout)
    if workers is None or workers == 1:
        return builtins.map
    return ProcessPoolMap(workers)


def n_workers(map_like: Callable) -> int:
    """How many chunks ``map_like`` runs at once: 1 for the builtin ``map``.

    Example:
        >>> n_workers(map), n_workers(ProcessPoolMap(4))
        (1, 4)
    """
    return int(getattr(map_like, "workers", 1))


def chunk_size_for(
    population_size: int, workers: int, *, chunks_per_worker: int = CHUNKS_PER_WORKER
) -> int:
    """The ``chunk_size`` for ``make_toolbox``: about ``chunks_per_worker`` chunks a worker.

    More than one chunk a worker balances the load (policies differ in episode length);
    many small chunks would each pay the rollout's fixed cost. One worker gets 0, the
    whole population in one batch. Results do not depend on the chunk size.

    Example:
        >>> chunk_size_for(200, 1), chunk_size_for(200, 2), chunk_size_for(200, 8)
        (0, 50, 13)
        >>> chunk_size_for(3, 4)
        1
    """
    population_size = check_int(population_size, "population_size", minimum=None, error=ConfigError)
    workers = check_int(workers, "workers", error=ConfigError)
    if workers == 1 or population_size <= 0:
        return 0
    return max(1, math.ceil(population_size / (workers * chunks_per_worker)))


def _import_distributed():
    try:
        import distributed
    except ImportError as exc:
        raise MissingExtraError(
            'running on a Dask cluster needs dask.distributed: pip install "basil-gp[dask]"'
        ) from exc
    return distributed
