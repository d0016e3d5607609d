"""Benchmark of ``bimadapt batch``: jobs per minute for 1 and 2 local workers, peak memory per
worker, and the scheduler's overhead per job. Prints measured figures (docs/batch.md uses them).

The building: N copies of the shipped specimen (a 100 mm butt joint), each with a realistic scan
of a left-right as-built at the joint's own profile step (2 mm: 51 profiles, Gocator 2350,
"realistic" condition), simulated once with seeds 0..N-1. Every run writes into a fresh folder (no
job is reused). Serial = workers=0 (no Dask). A long scan: one specimen scanned every 0.2 mm
(501 profiles, the count of a 1 m joint at 2 mm), run warm after the serial batch. The local
clusters are started here (one single-threaded worker per process, as ``run_batch`` does) so that
their workers can be asked for their peak RSS afterwards; the batch runs on them through
``scheduler=``.

Scheduler overhead per job, two ways: (a) the wall time per task of 500 trivial tasks submitted
and gathered like the batch's jobs; (b) for the batch itself, wall time x workers minus the summed
job times on the workers, per job (includes the client's hashing, the summary and idle tails).

Run:  .venv/bin/python scripts/bench_batch.py [--jobs 12] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SPECIMEN = ROOT / "ifc_samples" / "specimen_butt_joint.ifc"


def make_building(root: Path, n: int):
    from bimadapt.model import load_model
    from bimadapt.sense.scanfile import write_scan
    from bimadapt.sense.scenario import simulate_joint

    models, scans = [], root / "scans"
    scan_bytes = 0
    for k in range(n):
        m = root / "models" / f"spec_{k:03d}.ifc"
        m.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(SPECIMEN, m)
        scene = load_model(m)
        joint = next(iter(scene.joints.values()))
        run = simulate_joint(scene, joint, "left-right", "gocator2350", condition="realistic", seed=k)
        p = scans / m.stem / "1pbe48e0TOyAqG_LifLW1E.npz"
        p.parent.mkdir(parents=True, exist_ok=True)
        write_scan(run.sim.scan, p)
        scan_bytes += p.stat().st_size
        models.append(m)
    return models, scans, scan_bytes / n, run.sim.scan.n_profiles


def bench_long_scan(tmp: Path) -> dict:
    """One job on a long scan (the specimen every 0.2 mm: 501 profiles, as a 1 m joint at 2 mm)."""
    from bimadapt.batch import run_batch
    from bimadapt.model import load_model
    from bimadapt.sense.plan import PlanOptions
    from bimadapt.sense.scanfile import write_scan
    from bimadapt.sense.scenario import simulate_joint

    root = tmp / "long"
    m = root / "models" / "long.ifc"
    m.parent.mkdir(parents=True)
    shutil.copy(SPECIMEN, m)
    scene = load_model(m)
    joint = next(iter(scene.joints.values()))
    run = simulate_joint(scene, joint, "left-right", "gocator2350", condition="realistic", seed=1,
                         plan_options=PlanOptions(step_mm=0.2))
    p = root / "scans" / "long" / "1pbe48e0TOyAqG_LifLW1E.npz"
    p.parent.mkdir(parents=True)
    write_scan(run.sim.scan, p)
    s = run_batch([m], root / "scans", root / "out", workers=0, progress=False)
    r = s.rows[0]
    out = sum(f.stat().st_size for f in (root / "out" / "long").rglob("*") if f.is_file())
    return {"profiles": run.sim.scan.n_profiles, "scan_mib": p.stat().st_size / 2 ** 20, "out_mib": out / 2 ** 20,
            **{k: r[k] for k in ("status", "job_s", "job_cpu_s", "load_s", "perceive_s", "plan_s", "write_s")}}


def _peak_rss_mb() -> float:
    """This process's peak resident set (MiB): VmHWM of its address space (Linux). Not ru_maxrss,
    which a spawned worker inherits from the parent that forked it."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024.0
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _now_rss_mb() -> float:
    import psutil

    return psutil.Process().memory_info().rss / 2 ** 20


def _trivial(i):
    return i


def bench_cluster(models, scans, out: Path, n_workers: int) -> dict:
    from distributed import Client, LocalCluster

    from bimadapt.batch import run_batch

    t0 = time.perf_counter()
    with LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True, dashboard_address=None,
                      silence_logs=logging.ERROR) as cluster, Client(cluster) as client:
        client.wait_for_workers(n_workers)
        startup = time.perf_counter() - t0
        idle = client.run(_now_rss_mb)
        s = run_batch(models, scans, out, scheduler=cluster.scheduler_address, progress=False)
        peak = client.run(_peak_rss_mb)
        # (a) trivial tasks: the scheduler's round trip per task
        t1 = time.perf_counter()
        futs = client.map(_trivial, range(500), pure=False)
        client.gather(futs)
        trivial_ms = 1000 * (time.perf_counter() - t1) / 500
    job_s = [r["job_s"] for r in s.rows if r.get("job_s")]
    n = len(job_s)
    return {"workers": n_workers, "jobs": n, "startup_s": startup, "batch_s": s.wall_s,
            "mean_job_cpu_s": sum(r["job_cpu_s"] for r in s.rows) / n,
            "jobs_per_min": 60 * n / s.wall_s, "jobs_per_min_with_startup": 60 * n / (s.wall_s + startup),
            "mean_job_s": sum(job_s) / n, "worker_idle_rss_mb": sorted(idle.values()),
            "worker_peak_rss_mb": sorted(peak.values()), "trivial_task_ms": trivial_ms,
            "overhead_per_job_s": (s.wall_s * n_workers - sum(job_s)) / n, "statuses": s.counts}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=12, help="joints in the building (default 12)")
    ap.add_argument("--json", default=None, help="also write the figures here")
    args = ap.parse_args(argv)
    from bimadapt.batch import run_batch

    tmp = Path(tempfile.mkdtemp(prefix="bench_batch_"))
    try:
        t0 = time.perf_counter()
        models, scans, scan_bytes, profiles = make_building(tmp, args.jobs)
        print(f"building: {args.jobs} joints, {profiles} profiles per scan, {scan_bytes / 1024:.0f} KiB per scan "
              f"(simulated in {time.perf_counter() - t0:.1f} s); load average {os.getloadavg()[0]:.2f} on "
              f"{os.cpu_count()} CPUs", flush=True)
        s = run_batch(models, scans, tmp / "serial", workers=0, progress=False)
        n = len(s.rows)
        stages = {k: sum(r[k] for r in s.rows) / n for k in ("load_s", "perceive_s", "plan_s", "write_s")}
        serial = {"jobs": n, "batch_s": s.wall_s, "jobs_per_min": 60 * n / s.wall_s,
                  "mean_job_s": sum(r["job_s"] for r in s.rows) / n,
                  "mean_job_cpu_s": sum(r["job_cpu_s"] for r in s.rows) / n,
                  "stages_s": stages, "client_peak_rss_mb": _peak_rss_mb(), "statuses": s.counts}
        print(f"serial (no Dask): {serial['jobs_per_min']:.1f} jobs/min, {serial['mean_job_s']:.2f} s per job "
              f"({serial['mean_job_cpu_s']:.2f} s CPU; " + ", ".join(f"{k[:-2]} {v:.2f} s" for k, v in stages.items())
              + ")", flush=True)
        t1 = time.perf_counter()
        again = run_batch(models, scans, tmp / "serial", workers=0, progress=False)
        resume_s = time.perf_counter() - t1
        print(f"resume of the complete batch: {again.reused} reused, {resume_s:.2f} s "
              f"({1000 * resume_s / n:.1f} ms per job: hashing inputs and outputs)", flush=True)
        lj = bench_long_scan(tmp)
        print(f"a long scan (every 0.2 mm: {lj['profiles']} profiles, {lj['scan_mib']:.1f} MiB), warm, serial: "
              f"{lj['job_s']:.2f} s ({lj['job_cpu_s']:.2f} s CPU; perceive {lj['perceive_s']:.2f}, plan "
              f"{lj['plan_s']:.2f}, write {lj['write_s']:.2f}), {lj['out_mib']:.1f} MiB written", flush=True)
        figures = {"building": {"jobs": args.jobs, "profiles_per_scan": profiles, "scan_kib": scan_bytes / 1024,
                                "load_average": os.getloadavg()[0], "cpus": os.cpu_count()},
                   "serial": serial, "resume_s_per_job": resume_s / n, "long_scan": lj, "local": []}
        for n in (1, 2):
            r = bench_cluster(models, scans, tmp / f"local{n}", n)
            figures["local"].append(r)
            idle = "/".join(f"{v:.0f}" for v in r["worker_idle_rss_mb"])
            peak = "/".join(f"{v:.0f}" for v in r["worker_peak_rss_mb"])
            print(f"LocalCluster, {n} worker(s): {r['jobs_per_min']:.1f} jobs/min ({r['jobs_per_min_with_startup']:.1f} "
                  f"with the {r['startup_s']:.1f} s start-up), {r['mean_job_s']:.2f} s per job on a worker "
                  f"({r['mean_job_cpu_s']:.2f} s CPU); worker RSS "
                  f"idle {idle} MiB, peak {peak} MiB; scheduler overhead {r['trivial_task_ms']:.2f} ms per trivial task, "
                  f"{r['overhead_per_job_s']:.2f} s per batch job", flush=True)
        if args.json:
            Path(args.json).write_text(json.dumps(figures, indent=1) + "\n")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
