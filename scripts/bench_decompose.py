"""Benchmark: expected visible surfaces per sensor pose, and cached joint sections.

The straight specimen of seed 4.4.3 with a background plate 51 mm below the top faces; 51 Gocator
poses every 2 mm at the 500 mm standoff.

    .venv/bin/python scripts/bench_decompose.py

Prints the time of visible_surfaces per pose (triangulation line of sight, prebuilt caster) and of
JointDecomposition.section_at on a uniform joint.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
import trimesh

from bimadapt.decompose.raycast import RayCaster
from bimadapt.decompose.section import JointDecomposition, joint_section
from bimadapt.decompose.visibility import visible_surfaces
from bimadapt.frames import frame_from_axes
from bimadapt.sense.profiler import GOCATOR_2350

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from helpers_models import specimen_joint  # noqa: E402


def box(x0, y0, z0, x1, y1, z1):
    b = trimesh.creation.box(bounds=[[x0, y0, z0], [x1, y1, z1]])
    return np.asarray(b.vertices), np.asarray(b.faces)


def main():
    meshes = {
        "A": box(0, -100, -15, 100, -2, 0),
        "B": box(0, 2, -15, 100, 100, 0),
        "bg": box(-10, -300, -60, 110, 300, -51),
    }
    poses = [frame_from_axes([0, 1, 0], [1, 0, 0], [0, 0, -1], [s, 0, 500.0]) for s in np.arange(51) * 2.0]
    caster = RayCaster(meshes)
    visible_surfaces(None, poses[1], GOCATOR_2350, caster=caster)  # warm-up: trimesh copies, imports
    t0 = time.perf_counter()
    n_pieces = 0
    for T in poses:
        v = visible_surfaces(None, T, GOCATOR_2350, caster=caster)
        n_pieces += sum(len(p) for p in v.polylines.values())
    dt = time.perf_counter() - t0
    print(f"visible_surfaces: {dt / len(poses) * 1e3:.1f} ms per pose ({len(poses)} poses, {n_pieces} pieces)")

    joint = specimen_joint()
    t0 = time.perf_counter()
    dec = JointDecomposition(meshes, joint)
    t_build = time.perf_counter() - t0
    t0 = time.perf_counter()
    for s in np.arange(51) * 2.0:
        dec.section_at(s)
    t_cached = (time.perf_counter() - t0) / 51
    t0 = time.perf_counter()
    for s in np.arange(51) * 2.0:
        joint_section(dec.meshes, joint, s)
    t_fresh = (time.perf_counter() - t0) / 51
    print(f"JointDecomposition: build {t_build * 1e3:.1f} ms (uniform={dec.uniform}); "
          f"section_at {t_cached * 1e6:.1f} us cached vs {t_fresh * 1e3:.2f} ms recomputed")


if __name__ == "__main__":
    main()
