"""Benchmark: loading a large scan file (target: 10,000 profiles, ~10 M points, < 2 s, < 1 GB).

Writes a seeded synthetic scan to a temporary folder, then loads it in a fresh interpreter (so
the peak RSS counts the loading only, plus the interpreter and numpy) and prints the figures.
Also times slicing a world point cloud by a straight collection plan.

    .venv/bin/python scripts/bench_scanfile.py [--profiles 10000] [--points-per-profile 1000]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

CHILD = r"""
import resource, sys, time
t0 = time.perf_counter()
from bimadapt.sense.scanfile import read_scan
t1 = time.perf_counter()
scan = read_scan(sys.argv[1])
t2 = time.perf_counter()
rss_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
print(f"{scan.n_profiles} {scan.n_points} {t1 - t0:.3f} {t2 - t1:.3f} {rss_mb:.0f}")
"""


def make_scan(P: int, n: int, rng):
    from bimadapt.sense.scanfile import Scan, default_meta, sensor_meta
    from bimadapt.sense.profiler import GOCATOR_2350

    poses = np.repeat(np.array([[0, 1, 0, 0], [1, 0, 0, 0], [0, 0, -1, 500.0], [0, 0, 0, 1]])[None], P, axis=0)
    poses[:, 0, 3] = np.arange(P) * 2.0
    counts = rng.integers(n - n // 10, n + n // 10 + 1, P)
    offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    N = int(offsets[-1])
    points = np.empty((N, 2))
    points[:, 0] = rng.uniform(-80, 80, N)
    points[:, 1] = rng.normal(500, 0.02, N)
    return Scan(poses, points, offsets, default_meta(sensor_meta(GOCATOR_2350)), stamps=np.arange(P) / 5000.0)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--profiles", type=int, default=10_000)
    ap.add_argument("--points-per-profile", type=int, default=1000)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    from bimadapt.sense.scanfile import slice_naive, slice_points, write_scan

    rng = np.random.default_rng(0)
    with tempfile.TemporaryDirectory() as d:
        scan = make_scan(args.profiles, args.points_per_profile, rng)
        path = Path(d) / "big.npz"
        t = time.perf_counter()
        write_scan(scan, path)
        tw = time.perf_counter() - t
        size_mb = path.stat().st_size / 2**20
        del scan
        print(f"wrote {path.name}: {size_mb:.0f} MiB in {tw:.2f} s")
        for _ in range(args.repeat):
            out = subprocess.run([sys.executable, "-c", CHILD, str(path)], capture_output=True, text=True, check=True)
            P, N, t_imp, t_load, rss = out.stdout.split()
            print(f"read_scan: {P} profiles, {N} points: load {t_load} s (import {t_imp} s), peak RSS {rss} MB")

    # slicing a cloud by a straight plan: fast path vs the naive reference
    P, M = 500, 1_000_000
    poses = np.repeat(np.array([[0, 1, 0, 0], [1, 0, 0, 0], [0, 0, -1, 500.0], [0, 0, 0, 1]])[None], P, axis=0)
    poses[:, 0, 3] = np.arange(P) * 2.0
    cloud = np.column_stack([rng.uniform(0, 2 * P, M), rng.uniform(-80, 80, M), rng.normal(0, 1, M)])
    t = time.perf_counter()
    fast = slice_points(cloud, poses, 2.0)
    tf = time.perf_counter() - t
    t = time.perf_counter()
    ref = slice_naive(cloud, poses[:50], 2.0)
    tn = (time.perf_counter() - t) * P / 50
    print(f"slice_points: {P} planes x {M} points: {tf:.2f} s (naive reference, extrapolated from 50 planes: {tn:.1f} s); "
          f"{fast[1][-1]} points kept")
    assert np.array_equal(fast[1][:51] , ref[1])


if __name__ == "__main__":
    main()
