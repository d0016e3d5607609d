"""What a click costs: ``adapt`` on a 120 mm joint, 61 Gocator profiles, model to KRL + report, as a
fresh process and on the warm long-lived core process (``hostapi --serve``, the CAD hosts' route).

The joint: the shipped straight specimen (scripts/sample_profiles.py, seed 4.4.3, a 4 x 15 mm gap)
made 120 mm long, written to a temporary IFC; its left-right as-built scanned by the realistic
Gocator 2350 simulation (seed 0, a profile every 2 mm: 61 profiles).

- fresh: ``bimadapt adapt`` as a new process each run, wall time and its CPU time (user + system,
  from the child's rusage); numba's disk cache is warmed by one untimed run first, so no run pays
  for compiling (a fresh install's first run does: ~20 s, once).
- warm: one ``python -m bimadapt.hostapi --serve`` process through the host client
  (plugin/client/bimadapt_client.py); one untimed adapt first, then each run's wall time at the
  client and the server's CPU time (from /proc, Linux): the same scan again (a designer pressing
  adapt again; the cuts of the designed meshes are memoised, decompose/section.py), and once each
  a new scan of the same model (seeds 1..runs: what the process cannot have seen).

Median of ``--runs`` runs each (default 5); also the split of the fresh run's own timings
(plan.json timings_s: load, perceive, plan, reach, wall) and its import time (wall, from
``-X importtime``). On a shared machine the CPU times are the figures to compare (the load average
is printed with them); the targets (issue 17) are 2 s fresh and 0.5 s warm, wall on a quiet machine.

    .venv/bin/python scripts/bench_latency.py [--runs 5] [--json]
    .venv/bin/python scripts/bench_latency.py --engines    # embreex vs Open3D on the expected views' casts
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))
sys.path.insert(0, str(ROOT / "plugin" / "client"))

LENGTH_MM = 120.0
STEP_MM = 2.0


def make_joint(folder: Path, seeds=(0,)) -> tuple[Path, Path]:
    """The 120 mm specimen (IFC) and its simulated scan (.npz, seed 0) in ``folder``; also
    scan-SEED.npz for every other seed in ``seeds`` (the warm process's new scans)."""
    import sample_profiles as sp
    from make_samples import designs

    from bimadapt.model.ifc import write_ifc
    from bimadapt.model import load_model
    from bimadapt.sense.plan import PlanOptions
    from bimadapt.sense.scenario import simulate_joint

    faces = [
        ("specimen_block_a", "workpiece_a", "IfcBuildingElementProxy", sp._rect(-100, -15, -2, 0), LENGTH_MM, 0.0),
        ("specimen_block_b", "workpiece_b", "IfcBuildingElementProxy", sp._rect(2, -15, 100, 0), LENGTH_MM, 0.0),
    ]
    spec = sp._sample("specimen_120", "Straight specimen, 120 mm long", "butt", "square",
                      [(-2, 0), (-2, -15), (2, 0), (2, -15)], faces, LENGTH_MM)
    elements, joints = designs(spec)
    model = folder / "specimen_120.ifc"
    write_ifc(model, "specimen_120", elements, joints, schema="IFC4")
    scene = load_model(model)
    scans = {}
    for seed in seeds:
        run = simulate_joint(scene, scene.only_joint(), "left-right", "gocator2350", condition="realistic", seed=seed,
                             plan_options=PlanOptions(step_mm=STEP_MM))
        scans[seed], _ = run.save(folder / ("scan.npz" if seed == 0 else f"scan-{seed}.npz"), str(model))
    return model, Path(scans[seeds[0]])


def fresh_run(model, scan, out) -> tuple[float, float]:
    """(wall s, CPU s) of ``bimadapt adapt`` as a new process."""
    cmd = [str(Path(sys.executable).parent / "bimadapt"), "adapt", str(model), "--scan", str(scan), "--out", str(out)]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    p = subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if p.returncode not in (0, 1):
        raise SystemExit(f"adapt failed ({p.returncode}): {p.stderr.decode()[-500:]}")
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def _cpu_of(pid: int) -> float:
    """CPU seconds (user + system) of a live process, from /proc/PID/stat."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def warm_runs(model, scan, folder: Path, runs: int, new_scans=()) -> tuple[list, list]:
    """([(wall s, CPU s)] of ``runs`` repeats of the same adapt on the warm process, [the same] of one
    adapt of each scan in ``new_scans``: the same model, a scan the process has not seen)."""
    import bimadapt_client as bc

    py = sys.executable
    bc.adapt(model, None, scan, folder / "warm0", python=py)  # starts the server, loads, compiles
    pid = bc._SERVERS[py].proc.pid

    def timed(s, out):
        c, t = _cpu_of(pid), time.perf_counter()
        bc.adapt(model, None, s, out, python=py)
        return time.perf_counter() - t, _cpu_of(pid) - c

    same = [timed(scan, folder / f"warm{k + 1}") for k in range(runs)]
    new = [timed(s, folder / f"warm-new{k + 1}") for k, s in enumerate(new_scans)]
    bc.shutdown()
    return same, new


def import_time(model, scan, out) -> float:
    """Seconds of imports in a fresh ``python -X importtime -m bimadapt adapt`` (the top-level sum)."""
    p = subprocess.run([sys.executable, "-X", "importtime", "-m", "bimadapt", "adapt", str(model), "--scan", str(scan),
                        "--out", str(out)], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    total = 0
    for line in p.stderr.splitlines():
        parts = line.split("|")
        if line.startswith("import time:") and len(parts) == 3 and parts[1].strip().isdigit():
            if parts[2].startswith(" ") and not parts[2].startswith("  "):  # top level: its cumulative time
                total += int(parts[1])
    return total / 1e6


def cast_engines(model, scan, repeats: int = 5) -> dict:
    """The ray casts of the expected views, one per profile pose (no view reused: 61 casts), recorded
    once and replayed on embreex (RayCaster.cast, the product's engine; and its bare
    ``EmbreeScene.run``) and on Open3D's RaycastingScene (the engine before: scene built once, the
    same float32 rays, its bare ``cast_rays``, on its worker threads). Best of ``repeats`` passes, wall
    and process CPU s (Open3D casts on all cores, embreex on the calling thread)."""
    import numpy as np
    import open3d as o3d

    from bimadapt.decompose.expected import ExpectedViews
    from bimadapt.decompose.raycast import RayCaster
    from bimadapt.model import load_model
    from bimadapt.sense.scanfile import read_scan

    scene, sc = load_model(model), read_scan(scan)
    joint = scene.only_joint()
    from bimadapt.sense.provenance import sensor_of

    views = ExpectedViews(scene, joint, sensor_of(sc, None))
    rays, cast = [], views.caster.cast

    def record(o, d):
        rays.append((np.array(o, dtype=np.float64), np.array(d, dtype=np.float64)))
        return cast(o, d)

    views.caster.cast = record
    for T in sc.poses:
        views.cast(T)
    caster = RayCaster(scene.objects)
    o3 = o3d.t.geometry.RaycastingScene()
    for v, f in caster.meshes.values():
        o3.add_triangles(o3d.core.Tensor((v - caster.centre).astype(np.float32)), o3d.core.Tensor(f.astype(np.uint32)))
    f32 = [(np.ascontiguousarray(o - caster.centre, dtype=np.float32),
            np.ascontiguousarray(d / np.linalg.norm(d, axis=1)[:, None], dtype=np.float32)) for o, d in rays]
    o3_rays = [o3d.core.Tensor(np.hstack([o, d])) for o, d in f32]
    o3.cast_rays(o3_rays[0])  # Open3D commits its BVH on the first cast
    caster._scene.run(*f32[0], output=1)

    def best(fn):
        out = []
        for _ in range(repeats):
            w, c = time.perf_counter(), time.process_time()
            fn()
            out.append((time.perf_counter() - w, time.process_time() - c))
        return min(x for x, _ in out), min(y for _, y in out)

    res = {"casts": len(rays), "rays": int(sum(len(o) for o, _ in rays))}
    res["embreex_caster_s"] = best(lambda: [caster.cast(o, d) for o, d in rays])
    res["embreex_run_s"] = best(lambda: [caster._scene.run(o, d, output=1) for o, d in f32])
    res["open3d_cast_rays_s"] = best(lambda: [o3.cast_rays(r) for r in o3_rays])
    return res


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--engines", action="store_true",
                    help="only compare the ray-casting engines (embreex, Open3D) on the expected views' casts")
    args = ap.parse_args(argv)
    folder = Path(tempfile.mkdtemp(prefix="bench-latency-"))
    model, scan = make_joint(folder, seeds=(0,) if args.engines else tuple(range(args.runs + 1)))
    if args.engines:
        res = cast_engines(model, scan)
        print(json.dumps(res) if args.json else
              f"expected views' casts: {res['casts']} casts, {res['rays']} rays; best of 5, wall / process CPU s\n"
              + "\n".join(f"  {k[:-2]:<20} {w:.3f} / {c:.3f}" for k, (w, c) in ((k, v) for k, v in res.items() if k.endswith("_s"))))
        return 0
    fresh_run(model, scan, folder / "fresh0")  # numba's disk cache, the OS file cache
    fresh = [fresh_run(model, scan, folder / f"fresh{k + 1}") for k in range(args.runs)]
    timings = json.loads((folder / f"fresh{args.runs}" / "plan.json").read_text())["timings_s"]
    warm, warm_new = warm_runs(model, scan, folder, args.runs, [folder / f"scan-{k}.npz" for k in range(1, args.runs + 1)])
    imports = import_time(model, scan, folder / "imports")
    med = lambda xs: statistics.median(xs)  # noqa: E731
    res = {"profiles": json.loads((folder / "fresh1" / "plan.json").read_text())["profiles"], "runs": args.runs,
           "fresh_wall_s": med([w for w, _ in fresh]), "fresh_cpu_s": med([c for _, c in fresh]),
           "warm_wall_s": med([w for w, _ in warm]), "warm_cpu_s": med([c for _, c in warm]),
           "warm_new_scan_wall_s": med([w for w, _ in warm_new]), "warm_new_scan_cpu_s": med([c for _, c in warm_new]),
           "fresh_imports_s": imports, "fresh_import_share": imports / med([w for w, _ in fresh]),
           "fresh_timings_s": timings,
           "load_avg_1min": os.getloadavg()[0]}
    if args.json:
        print(json.dumps(res, indent=1))
    else:
        print(f"adapt, {LENGTH_MM:g} mm joint, {res['profiles']} Gocator profiles, model -> KRL + report "
              f"(median of {args.runs}; load average {res['load_avg_1min']:.1f})")
        print(f"  fresh process   wall {res['fresh_wall_s']:.2f} s   cpu {res['fresh_cpu_s']:.2f} s   "
              f"(imports {imports:.2f} s wall, {100 * res['fresh_import_share']:.0f} % of the wall; numba cache warm)")
        print(f"  warm core       wall {res['warm_wall_s']:.2f} s   cpu {res['warm_cpu_s']:.2f} s   (the same scan again)")
        print(f"  warm, new scan  wall {res['warm_new_scan_wall_s']:.2f} s   cpu {res['warm_new_scan_cpu_s']:.2f} s   "
              "(the same model, a scan the process has not seen)")
        print("  fresh run's stages: " + ", ".join(f"{k} {v:.2f} s" for k, v in timings.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
