"""Benchmark of joint discovery (model/discover.py) on a larger generated building.

The test building of tests/model/helpers_building.py repeated ``--bays`` times along x (22 elements
and 7 designed joints per bay: door linings, facade panels, a slab edge, distractors), IFC4 in metres.
Printed: elements, designed and found joints (and whether they match pair for pair), the kernel's
tessellation time alone, the median discovery time over --repeat runs (tessellation included), the
time to write the output model and review list, and the output size.

    .venv/bin/python scripts/bench_discover.py [--bays 25] [--repeat 3] [--schema IFC4] [--unit m]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "model"))

from helpers_building import write_building  # noqa: E402

from bimadapt.model.discover import DiscoverOptions, discover_joints, write_discovered  # noqa: E402
from bimadapt.model.ifc import open_ifc, tessellate_elements  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bays", type=int, default=25)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--schema", default="IFC4", choices=("IFC2X3", "IFC4", "IFC4X3"))
    ap.add_argument("--unit", default="m", choices=("m", "mm", "ft"))
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "building.ifc"
        t0 = time.perf_counter()
        truth = write_building(path, schema=args.schema, unit=args.unit, bays=args.bays)
        t_build = time.perf_counter() - t0
        f = open_ifc(path)
        elements = [e for e in f.by_type("IfcElement") if e.Representation is not None and not e.is_a("IfcOpeningElement")]
        t0 = time.perf_counter()
        tessellate_elements(f, elements, DiscoverOptions().chord_error_mm)
        t_tess = time.perf_counter() - t0
        times, proposals = [], []
        for _ in range(max(1, args.repeat)):
            t0 = time.perf_counter()
            proposals = discover_joints(path, gap_mm=(2.0, 25.0))
            times.append(time.perf_counter() - t0)
        times.sort()
        t0 = time.perf_counter()
        out = write_discovered(path, proposals, Path(tmp) / "out.ifc", Path(tmp) / "out.csv")
        t_write = time.perf_counter() - t0
        found = {frozenset((p.element_a, p.element_b)) for p in proposals}
        match = found == {t.pair for t in truth} and len(proposals) == len(truth)
        print(f"building: {args.schema}, unit {args.unit}, {args.bays} bays, {len(elements)} elements with a body "
              f"(generated in {t_build:.2f} s)")
        print(f"designed joints {len(truth)}, proposed {len(proposals)}, pair for pair: {'yes' if match else 'NO'}")
        print(f"tessellation alone: {t_tess:.2f} s")
        print(f"discovery (median of {len(times)}): {times[len(times) // 2]:.2f} s "
              f"({1000 * times[len(times) // 2] / max(1, len(elements)):.1f} ms per element)")
        print(f"write model + review: {t_write:.2f} s, output {out.stat().st_size / 1e6:.2f} MB")
    return 0 if match else 1


if __name__ == "__main__":
    sys.exit(main())
