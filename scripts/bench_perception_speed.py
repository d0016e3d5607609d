"""Whole perception cost per profile on the held-out field family, with the scene search tracked along
the scan (the default, AssociationOptions.scene_track) and over the whole window for every profile
(scene_track None), in one process, alternating, best of N: thread CPU and wall medians per profile
(the bench's ms_per_profile_cpu_median / ms_per_profile_median / ms_per_profile_fit_median) and the
accuracy figures of each, which must be identical.

    .venv/bin/python scripts/bench_perception_speed.py [--seeds 9101 9102 9103] [--models butt_square ...]
        [--repeat 3] [--json out.json]
"""

import argparse
import json
import sys
from pathlib import Path

import bimadapt.pipeline as pipeline
from bimadapt.bench import _simulate, field_cases, run_case
from bimadapt.sense.field import FIELD_MODELS, HELDOUT_SEEDS

ROOT = Path(__file__).resolve().parents[1]
TIMES = ("ms_per_profile_cpu_median", "ms_per_profile_median", "ms_per_profile_fit_median", "ms_per_profile_mean")
ACCURACY = ("direct_share", "silent_errors", "position_mean_mm", "width_mean_mm", "gross_errors", "covered_2sigma")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=list(HELDOUT_SEEDS))
    ap.add_argument("--models", nargs="+", default=list(FIELD_MODELS))
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json")
    a = ap.parse_args(argv)
    default = pipeline._association_options

    def whole_window(*args, **kw):
        return default(*args, **kw).with_(scene_track=None)

    out = []
    for case in field_cases(ROOT, a.seeds):
        if case.name.split("/")[1] not in a.models:
            continue
        sim = _simulate(case)
        best = {}
        for _ in range(a.repeat):
            for name, assoc in (("whole", whole_window), ("tracked", default)):
                pipeline._association_options = assoc
                try:
                    r = run_case(case, simulated=sim)
                finally:
                    pipeline._association_options = default
                if name not in best or r["ms_per_profile_cpu_median"] < best[name]["ms_per_profile_cpu_median"]:
                    best[name] = r
        rec = {"case": case.name, **{n: {k: r[k] for k in TIMES + ACCURACY} for n, r in best.items()}}
        rec["identical"] = all(best["whole"][k] == best["tracked"][k] for k in ACCURACY)
        out.append(rec)
        w, t = rec["whole"], rec["tracked"]
        print(f"{case.name:34s} cpu ms/profile {w['ms_per_profile_cpu_median']:6.2f} -> {t['ms_per_profile_cpu_median']:6.2f}  "
              f"wall {w['ms_per_profile_median']:6.2f} -> {t['ms_per_profile_median']:6.2f}  "
              f"accuracy {'identical' if rec['identical'] else 'DIFFERS'}", flush=True)
    if a.json:
        Path(a.json).write_text(json.dumps(out, indent=1) + "\n", encoding="utf-8")
    return 0 if all(r["identical"] for r in out) else 1


if __name__ == "__main__":
    sys.exit(main())
