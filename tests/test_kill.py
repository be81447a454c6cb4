"""``basil evolve`` whose workers are killed: one message, status 2, a checkpoint that
resumes to the uninterrupted run's archive (a local process pool and a Dask cluster)."""

from __future__ import annotations

import logging
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from distributed import LocalCluster

BASIL = shutil.which("basil", path=str(Path(sys.executable).parent)) or "basil"
ARGS = ["Acrobot-v1", "--population", "40", "--generations", "8", "--episodes", "4",
        "--test-episodes", "10", "--validation-episodes", "10", "--target", "1e9",
        "--checkpoint-every", "1", "--improve", "0", "--seed", "2", "--quiet"]


def basil(*args, timeout=240):
    return subprocess.run([BASIL, *map(str, args)], capture_output=True, text=True,
                          timeout=timeout)


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    out = tmp_path_factory.mktemp("full") / "run"
    done = basil("evolve", *ARGS, "--out", out)
    assert done.returncode == 0, done.stderr
    return out


def wait_for_checkpoint(out: Path, proc: subprocess.Popen) -> None:
    deadline = time.time() + 120
    while not (out / "checkpoint.json").exists():
        assert proc.poll() is None and time.time() < deadline, "no checkpoint was written"
        time.sleep(0.02)


def assert_stopped_with_one_message(proc: subprocess.Popen, out: Path) -> str:
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 2, err
    assert "Traceback" not in err and "Task exception" not in err, err
    assert err.count("\n") <= 3 and f"resume with 'basil evolve --resume {out}'" in err, err
    return err


def assert_same_run(out: Path, reference: Path) -> None:
    for name in ("archive.json", "best.basil"):
        assert (out / name).read_text() == (reference / name).read_text(), name


def children(pid: int) -> list[int]:
    path = Path(f"/proc/{pid}/task/{pid}/children")
    return [int(c) for c in path.read_text().split()] if path.exists() else []


@pytest.mark.skipif(not Path("/proc/self/task").exists(), reason="needs /proc")
def test_a_killed_pool_worker_stops_the_run_and_it_resumes(tmp_path, uninterrupted):
    out = tmp_path / "run"
    proc = subprocess.Popen([BASIL, "evolve", *ARGS, "--out", str(out), "--workers", "2"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    wait_for_checkpoint(out, proc)
    workers = [c for c in children(proc.pid) if children(c) == []]
    assert workers, "the pool has no worker processes"
    os.kill(workers[-1], signal.SIGKILL)
    assert_stopped_with_one_message(proc, out)
    resumed = basil("evolve", "--resume", out, "--workers", "2")
    assert resumed.returncode == 0, resumed.stderr
    assert_same_run(out, uninterrupted)


def test_the_last_dask_worker_gone_stops_the_run_and_it_resumes(tmp_path, uninterrupted):
    with LocalCluster(n_workers=1, processes=False, threads_per_worker=1, protocol="tcp",
                      dashboard_address=":0", silence_logs=logging.CRITICAL) as cluster:
        out = tmp_path / "run"
        address = cluster.scheduler_address
        proc = subprocess.Popen(
            [BASIL, "evolve", *ARGS, "--out", str(out), "--dask", address,
             "--dask-timeout", "2"],
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        wait_for_checkpoint(out, proc)
        started = time.monotonic()
        cluster.scale(0)
        err = assert_stopped_with_one_message(proc, out)
        assert time.monotonic() - started < 30 and "no worker for 2 s" in err, err
        cluster.scale(1)
        resumed = basil("evolve", "--resume", out, "--dask", address)
        assert resumed.returncode == 0, resumed.stderr
    assert_same_run(out, uninterrupted)
