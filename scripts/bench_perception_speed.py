"""Whole perception cost per profile on the held-out field family, along three routes of the scene
search, in one process, alternating, best of N: tracked along the scan (the default:
AssociationOptions.scene_track, searching its near window first, scene_track_near), tracked by a
search of the small window only (scene_track_near None), and over the whole window for every
profile (scene_track None). Per route: thread CPU and wall medians per profile (the bench's ms_per_profile_cpu_median /
ms_per_profile_median / ms_per_profile_fit_median), the mean, and the accuracy figures.

The check (exit 1 when it fails): tracking must not change the answer. Per profile, against the
whole-window route:
- where both routes fit it in the same basin (each workpiece's fit within BASIN_MM), the gap centre
  and the width agree within TOLERANCE_MM (tests/test_scene_track.py's tolerance);
- where they do not (the whole window's optimum lies elsewhere: a scene ambiguous over the window, a
  false optimum there), the tracked route's gap-centre error against the truth is no larger than
  the whole route's (a no fit counts as an infinite error): tracking may keep a profile on its
  neighbours' scene, never move it farther from the truth.

    .venv/bin/python scripts/bench_perception_speed.py [--seeds 9201 9202 ...] [--models butt_square ...]
        [--repeat 3] [--json out.json]

Run it on a quiet machine for the speed figures (OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1: one core);
on a loaded one the CPU times are inflated too.
"""

import argparse
import json
import sys
from pathlib import Path

import numpy as np

import bimadapt.pipeline as pipeline
from bimadapt.bench import _errors, _simulate, field_cases, run_case
from bimadapt.sense.field import FIELD_MODELS, HELDOUT_SEEDS

ROOT = Path(__file__).resolve().parents[1]
TIMES = ("ms_per_profile_cpu_median", "ms_per_profile_median", "ms_per_profile_fit_median", "ms_per_profile_mean")
ACCURACY = ("direct_share", "silent_errors", "silent_errors_perception", "position_mean_mm", "width_mean_mm",
            "gross_errors", "covered_2sigma")
TOLERANCE_MM = 0.02
"""Tracked and whole-window routes agree on a profile's gap centre and width within this (mm)."""
BASIN_MM = 1.0
"""Fits (x, z mm; theta deg) further apart than this are different optima, not one refined twice."""
ROUTES = ("whole", "search", "tracked")


def _route(name, default):
    if name == "whole":
        return lambda *a, **k: default(*a, **k).with_(scene_track=None)
    if name == "search":
        return lambda *a, **k: default(*a, **k).with_(scene_track_near=None)
    return default


def compare(whole, tracked, truth, joint) -> dict:
    """Per-profile agreement of a tracked route's PerceivedJoint with the whole-window route's."""
    ew, et = _errors(whole, truth, joint), _errors(tracked, truth, joint)
    valid = truth.valid
    both = valid & whole.ok & tracked.ok
    same = both & (np.abs(whole.fits - tracked.fits).max(axis=(1, 2)) <= BASIN_MM)
    dc = np.linalg.norm(np.asarray(whole.geometry.centre) - np.asarray(tracked.geometry.centre), axis=1)
    dw = np.abs(np.asarray(whole.geometry.width_opening) - np.asarray(tracked.geometry.width_opening))
    off = same & ((dc > TOLERANCE_MM) | (dw > TOLERANCE_MM))
    other = valid & ~same & (whole.ok | tracked.ok)
    err_w = np.where(whole.ok, ew["position"], np.inf)
    err_t = np.where(tracked.ok, et["position"], np.inf)
    worse = other & (err_t > err_w + TOLERANCE_MM)
    return {"same_basin": int(same.sum()), "max_centre_diff_mm": float(dc[same].max()) if same.any() else 0.0,
            "max_width_diff_mm": float(dw[same].max()) if same.any() else 0.0, "beyond_tolerance": np.flatnonzero(off).tolist(),
            "other_basin": np.flatnonzero(other).tolist(),
            "other_basin_error_mm": {"whole": [float(v) for v in err_w[other]], "tracked": [float(v) for v in err_t[other]]},
            "flags_differ": int(np.sum(valid & (whole.flags != tracked.flags))),
            "tracked_worse": np.flatnonzero(worse).tolist(), "ok": not off.any() and not worse.any()}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=list(HELDOUT_SEEDS))
    ap.add_argument("--models", nargs="+", default=list(FIELD_MODELS))
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json")
    a = ap.parse_args(argv)
    default, perceive = pipeline._association_options, pipeline.perceive
    kept = {}

    def keeping(*args, **kw):
        kept["pj"] = perceive(*args, **kw)
        return kept["pj"]

    out = []
    for case in field_cases(ROOT, a.seeds):
        if case.name.split("/")[1] not in a.models:
            continue
        sim = _simulate(case)
        best, pjs = {}, {}
        for _ in range(a.repeat):
            for name in ROUTES:
                pipeline._association_options, pipeline.perceive = _route(name, default), keeping
                try:
                    r = run_case(case, simulated=sim)
                finally:
                    pipeline._association_options, pipeline.perceive = default, perceive
                pjs[name] = kept["pj"]
                if name not in best or r["ms_per_profile_cpu_median"] < best[name]["ms_per_profile_cpu_median"]:
                    best[name] = r
        rec = {"case": case.name, **{n: {k: r[k] for k in TIMES + ACCURACY} for n, r in best.items()}}
        scene, joint, spec, run = sim
        rec["check"] = {n: compare(pjs["whole"], pjs[n], run.truth, joint) for n in ("search", "tracked")}
        out.append(rec)
        w, s, t = rec["whole"], rec["search"], rec["tracked"]
        c = rec["check"]["tracked"]
        print(f"{case.name:34s} cpu ms/profile whole {w['ms_per_profile_cpu_median']:5.2f} search "
              f"{s['ms_per_profile_cpu_median']:5.2f} tracked {t['ms_per_profile_cpu_median']:5.2f} (fit "
              f"{t['ms_per_profile_fit_median']:5.2f} wall, mean {t['ms_per_profile_mean']:5.2f})  same basin "
              f"{c['same_basin']} max diff {c['max_centre_diff_mm']:.4f}/{c['max_width_diff_mm']:.4f} mm, other basin "
              f"{len(c['other_basin'])}  {'ok' if all(v['ok'] for v in rec['check'].values()) else 'FAILS'}", flush=True)
    if a.json:
        Path(a.json).write_text(json.dumps(out, indent=1) + "\n", encoding="utf-8")
    for n in ROUTES:
        v = [r[n]["ms_per_profile_cpu_median"] for r in out]
        if v:
            print(f"{n:8s} cpu ms/profile, median over cases {np.median(v):.3f}, max {np.max(v):.3f}")
    return 0 if all(all(v["ok"] for v in r["check"].values()) for r in out) else 1


if __name__ == "__main__":
    sys.exit(main())
