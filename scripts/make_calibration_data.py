"""Write the sample calibration data set of seed 4.3.6 into core/bimadapt/data/calibration/.

The dissertation publishes only summary figures (its Figs 4.12 and 4.13 are plots, and the tube
measurements of 4.3.6.1 are given as a mean and standard deviation). This script reconstructs raw
measurement tables that reproduce those summaries when fitted with bimadapt.plan.calibration:

- caulk_specific_volume.csv: 8 tubes; mean 631 mm^3/g, sample sd 8 mm^3/g (4.3.6.1);
- caulk_flowrate.csv: trials around 12.5 psi with the internal nozzle; the least-squares line gives
  239 mm^3/s at 12.5 psi with a slope (local sensitivity) of 278 mm^3/s per psi and a prediction
  sigma of 35 mm^3/s at exactly 12.5 psi (4.3.6.2, Fig 4.12);
- robot_speed.csv: 3 repetitions at each of 5 speed percentages; 205 mm/s at 100 % (Fig 4.13).

Instrument values (diameters, plunger positions, gauge readings, durations, weights) are seeded
draws of plausible magnitude, rounded to the instrument's resolution; the targets are built in
before rounding, so the fits reproduce them to the rounding. Deterministic: same files each run.

    .venv/bin/python scripts/make_calibration_data.py [--out core/bimadapt/data/calibration]
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

SEED = 4306
SPECIFIC_VOLUME = (631.0, 8.0, 8)  # mean mm^3/g, sd, tubes
FLOWRATE = (12.5, 239.0, 278.0, 35.0, 14)  # psi, mm^3/s at it, slope per psi, prediction sigma, trials
ROBOT_SPEED = (205.0, (10, 20, 30, 40, 50), 3, 200.0)  # mm/s at 100 %, percentages, repetitions, mm

NOTE = """# Sample calibration data (reconstructed)

These tables are NOT the dissertation's raw measurements, which were not published. They are
reconstructed by `scripts/make_calibration_data.py` (seeded, deterministic) from the summary figures
of seed section 4.3.6 so that the fits in `bimadapt.plan.calibration` reproduce them:

| file | fit | published summary |
|---|---|---|
| caulk_specific_volume.csv | mean, sample sd over 8 tubes | 631 mm^3/g, sd 8 mm^3/g |
| caulk_flowrate.csv | least-squares line of flowrate on mean pressure | 239 mm^3/s at 12.5 psi, 278 mm^3/s per psi, prediction sigma 35 mm^3/s |
| robot_speed.csv | line through the origin of speed on percentage | 205 mm/s at 100 % |

Columns (mm, g, s, psi):
- caulk_specific_volume.csv: tube, inner_diameter_mm, plunger_before_mm, plunger_after_mm
  (back of the plunger to the end of the tube), mass_before_g, mass_after_g.
- caulk_flowrate.csv: trial, pressure_start_psi, pressure_end_psi, duration_s, mass_g
  (flowrate = mass / duration * specific volume).
- robot_speed.csv: percent, repetition, distance_mm, duration_s.

Regenerate with `.venv/bin/python scripts/make_calibration_data.py`.
"""


def _standardised(rng, n):
    z = rng.normal(size=n)
    return (z - z.mean()) / z.std(ddof=1)


def specific_volume_rows(rng):
    mean, sd, n = SPECIFIC_VOLUME
    sv = mean + sd * _standardised(rng, n)
    rows = []
    for i in range(n):
        d = round(47.0 + rng.normal(0.0, 0.05), 2)
        m_before = round(440.0 + rng.normal(0.0, 3.0), 1)
        m_disp = 380.0 + rng.uniform(0.0, 30.0)
        m_after = round(m_before - m_disp, 1)
        m = m_before - m_after
        travel = sv[i] * m / (math.pi * d * d / 4.0)
        before = round(205.0 + rng.uniform(-2.0, 2.0), 2)
        rows.append((i + 1, d, before, round(before - travel, 2), m_before, m_after))
    return ["tube,inner_diameter_mm,plunger_before_mm,plunger_after_mm,mass_before_g,mass_after_g"] + [
        f"{a},{b:.2f},{c:.2f},{d:.2f},{e:.1f},{f:.1f}" for a, b, c, d, e, f in rows]


def flowrate_rows(rng, specific_volume):
    p0, q0, slope, sigma, n = FLOWRATE
    # gauge readings to 0.05 psi around the operating pressure
    start = np.round((p0 + rng.uniform(-0.25, 0.3, n)) / 0.05) * 0.05
    end = np.round((start - rng.uniform(0.0, 0.2, n)) / 0.05) * 0.05
    x = 0.5 * (start + end)
    X = np.column_stack([np.ones(n), x - x.mean()])
    e = rng.normal(size=n)
    e -= X @ np.linalg.lstsq(X, e, rcond=None)[0]  # orthogonal to the line: the fit is exact
    sxx = np.sum((x - x.mean()) ** 2)
    s = sigma / math.sqrt(1.0 + 1.0 / n + (p0 - x.mean()) ** 2 / sxx)
    e *= s / math.sqrt(np.sum(e**2) / (n - 2))
    q = q0 + slope * (x - p0) + e
    duration = np.round(rng.uniform(20.0, 40.0, n), 2)
    mass = q * duration / specific_volume
    return ["trial,pressure_start_psi,pressure_end_psi,duration_s,mass_g"] + [
        f"{i + 1},{start[i]:.2f},{end[i]:.2f},{duration[i]:.2f},{mass[i]:.3f}" for i in range(n)]


def robot_speed_rows(rng):
    k, percents, reps, dist = ROBOT_SPEED
    rows = ["percent,repetition,distance_mm,duration_s"]
    noise = rng.normal(0.0, 0.01, (len(percents), reps))
    w = np.asarray(percents, float)[:, None] ** 2 * np.ones((1, reps))
    noise -= np.sum(w * noise) / np.sum(w)  # the fit through the origin gives k exactly
    for i, p in enumerate(percents):
        for r in range(reps):
            v = k * p / 100.0 * (1.0 + noise[i, r])
            rows.append(f"{p},{r + 1},{dist:.1f},{dist / v:.3f}")
    return rows


def write(folder: Path) -> list[Path]:
    rng = np.random.default_rng(SEED)
    folder.mkdir(parents=True, exist_ok=True)
    out = []
    sv = specific_volume_rows(rng)
    # the flowrate trials convert weight to volume with the calibrated specific volume (its mean)
    files = {
        "caulk_specific_volume.csv": sv,
        "caulk_flowrate.csv": flowrate_rows(rng, SPECIFIC_VOLUME[0]),
        "robot_speed.csv": robot_speed_rows(rng),
    }
    for name, rows in files.items():
        p = folder / name
        p.write_text("\n".join(rows) + "\n", encoding="utf-8")
        out.append(p)
    note = folder / "README.md"
    note.write_text(NOTE, encoding="utf-8")
    return out + [note]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    root = Path(__file__).resolve().parents[1]
    ap.add_argument("--out", type=Path, default=root / "core" / "bimadapt" / "data" / "calibration")
    args = ap.parse_args(argv)
    for p in write(args.out):
        print(p)


if __name__ == "__main__":
    main()
