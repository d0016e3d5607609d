"""Benchmark: a 51-profile Gocator 2350 scan of the straight specimen (target: under 1 s).

The specimen of seed 4.4.3: two 100 x 98 x 15 mm blocks with a 4 mm gap (world = specimen frame),
sensor poses every 2 mm along the joint at the 500 mm standoff (seed 4.3.3).

    .venv/bin/python scripts/bench_simulate.py [--repeat 7]

Prints the cold time (ray-caster build + simulation, what a one-off CLI call pays) and the median
warm time with a prebuilt caster, for the ideal and realistic conditions.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import trimesh

from bimadapt.decompose.raycast import RayCaster
from bimadapt.frames import frame_from_axes
from bimadapt.sense.profiler import GOCATOR_2350
from bimadapt.sense.simulate import IDEAL, REALISTIC, simulate_scan


def specimen():
    out = {}
    for k, (y0, y1) in {"A": (-100.0, -2.0), "B": (2.0, 100.0)}.items():
        b = trimesh.creation.box(bounds=[[0.0, y0, -15.0], [100.0, y1, 0.0]])
        out[k] = (np.asarray(b.vertices), np.asarray(b.faces))
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args()
    meshes = specimen()
    poses = np.array([frame_from_axes([0, 1, 0], [1, 0, 0], [0, 0, -1], [s, 0, 500.0]) for s in np.arange(51) * 2.0])

    t0 = time.perf_counter()
    import open3d  # noqa: F401  (a one-off per process)

    t_import = time.perf_counter() - t0
    t0 = time.perf_counter()
    caster = RayCaster(meshes)
    t_build = time.perf_counter() - t0
    t0 = time.perf_counter()
    sim = simulate_scan(None, GOCATOR_2350, poses, REALISTIC, seed=1, caster=caster)
    t_cold = time.perf_counter() - t0 + t_build
    print(f"profiles: {sim.scan.n_profiles}, points: {sim.scan.n_points}")
    print(f"import open3d (once per process): {t_import * 1e3:.1f} ms")
    print(f"cold (build caster {t_build * 1e3:.1f} ms + first scan): {t_cold * 1e3:.1f} ms")
    for cond in (IDEAL, REALISTIC):
        times = []
        for i in range(args.repeat):
            t0 = time.perf_counter()
            simulate_scan(None, GOCATOR_2350, poses, cond, seed=i, caster=caster)
            times.append(time.perf_counter() - t0)
        print(f"warm {cond.name}: median {statistics.median(times) * 1e3:.1f} ms over {args.repeat} (min {min(times) * 1e3:.1f} ms)")
    t0 = time.perf_counter()
    simulate_scan(meshes, GOCATOR_2350, poses, REALISTIC, seed=1)
    print(f"one call from meshes (builds its own caster): {(time.perf_counter() - t0) * 1e3:.1f} ms; target < 1000 ms")


if __name__ == "__main__":
    main()
