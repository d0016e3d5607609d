"""The batch on a real Dask cluster on loopback: a scheduler and two workers as separate processes,
one of them killed (SIGKILL) mid-run. Every job still completes exactly once, with the serial run's bytes."""

import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from bimadapt.batch import run_batch
from bimadapt.batch.jobs import MANIFEST


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _dask() -> list:
    exe = Path(sys.executable).with_name("dask")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "dask"]


def _manifests(out: Path) -> int:
    return len(list(out.glob(f"*/*/{MANIFEST}"))) if out.is_dir() else 0


@pytest.fixture
def cluster(tmp_path):
    """(address, [worker Popen, worker Popen]); everything is killed afterwards."""
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
           "NUMBA_NUM_THREADS": "1"}
    logs = [open(tmp_path / f"{n}.log", "wb") for n in ("scheduler", "worker0", "worker1")]
    procs = [subprocess.Popen(_dask() + ["scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
                              stdout=logs[0], stderr=subprocess.STDOUT, env=env, start_new_session=True)]
    try:
        from distributed import Client

        workers = [subprocess.Popen(_dask() + ["worker", address, "--nworkers", "1", "--nthreads", "1", "--no-dashboard",
                                               "--host", "127.0.0.1", "--name", f"w{i}"],
                                    stdout=logs[1 + i], stderr=subprocess.STDOUT, env=env, start_new_session=True)
                   for i in range(2)]
        procs += workers
        with Client(address, timeout="60s") as client:
            client.wait_for_workers(2, timeout=120)
        yield address, workers
    finally:
        for p in reversed(procs):
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGKILL)
            p.wait(timeout=30)
        for f in logs:
            f.close()


def test_killing_a_worker_mid_batch_still_completes_every_job_once_with_the_serial_bytes(
        building, serial_run, cluster, tmp_path, output_files):
    address, workers = cluster
    out = tmp_path / "cluster"
    box = {}

    def run():
        try:
            box["summary"] = run_batch(building.models, building.scans, out, scheduler=address, progress=False)
        except BaseException as exc:  # surfaced below
            box["error"] = exc

    from distributed import Client

    t = threading.Thread(target=run, daemon=True)
    t.start()
    victim = workers[0]
    with Client(address, timeout="30s") as watch:
        w0 = next(a for a, w in watch.scheduler_info()["workers"].items() if w["name"] == "w0")

        def held():
            return [k for k in watch.processing().get(w0, ()) if str(k).startswith("bimadapt-job-")]

        # about half-way (both workers share the first half, one does the rest), while w0 holds a job
        deadline = time.monotonic() + 240
        while t.is_alive() and time.monotonic() < deadline and not (_manifests(out) >= building.n_jobs // 2 and held()):
            time.sleep(0.05)
        done_at_kill, holding = _manifests(out), held()
        os.killpg(victim.pid, signal.SIGKILL)
        victim.wait(timeout=30)
    assert holding, "the killed worker held no job"
    t.join(timeout=300)
    assert not t.is_alive(), "the batch did not finish after a worker was killed"
    assert "error" not in box, box.get("error")
    assert 0 < done_at_kill < building.n_jobs, "the worker was not killed mid-run"
    summary = box["summary"]
    assert summary.engine == address and summary.ran == building.n_jobs
    # every job exactly once, with the serial run's verdicts
    keys = [(r["model"], r["joint"]) for r in summary.rows]
    assert len(keys) == len(set(keys)) == building.n_rows
    assert [(r["model"], r["joint"], r["status"], r["error"]) for r in summary.rows] == \
        [(r["model"], r["joint"], r["status"], r["error"]) for r in serial_run.rows]
    # every output file byte-identical to the serial run's, none missing, none extra
    assert output_files(out) == output_files(building.root / "serial")
