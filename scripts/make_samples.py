"""Generate the sample joint models: ifc_samples/*.ifc (IFC4, one also IFC4X3) and usd_scenes/*.usda.

The sections come from scripts/sample_profiles.py (authored with build123d); the embedded metadata
is the dissertation's caulking set-up (seed 4.3.6, 4.4): DAP Alex acrylic latex caulk at
631 mm^3/g, 239 mm^3/s at 12.5 psi through the 2.4 mm inner nozzle (4.5 mm^2) inside the 8 mm outer
nozzle. Tolerances are sample choices, scaled to each gap (see ``bimadapt.model.scene.default_tolerances``).
Deterministic: fixed GUIDs and time stamps, so a regeneration is byte-identical.

    .venv/bin/python scripts/make_samples.py            # regenerate into the repository
    .venv/bin/python scripts/make_samples.py --out DIR  # somewhere else (the tests compare)
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from sample_profiles import all_samples  # noqa: E402

from bimadapt.frames import make_pose  # noqa: E402
from bimadapt.model.ifc import ElementDesign, JointDesign, read_ifc, write_ifc  # noqa: E402
from bimadapt.model.scene import Joint, Uncertainties, default_fill, default_tolerances  # noqa: E402
from bimadapt.model.usd import write_usd  # noqa: E402

ROOT = HERE.parent
IFC4X3_ALSO = ("specimen_butt_joint",)


def designs(spec):
    T = spec.pose
    elements = []
    for prof in spec.profiles:
        elements.append(ElementDesign(
            key=prof.name, name=prof.name.replace("_", " "), ifc_class=prof.element_type,
            T_world_object=T @ make_pose(t=[0.0, 0.0, prof.z_offset_mm]),
            profile=prof.segments, extrusion_mm=prof.length_mm,
            predefined_type="USERDEFINED" if prof.element_type == "IfcBuildingElementProxy" else None,
            object_type="WORKPIECE" if prof.element_type == "IfcBuildingElementProxy" else None,
        ))
    process, construction = default_tolerances(spec.gap_width_mm)
    fill = default_fill(spec.sensor_step_mm)
    joint = Joint(
        id="", name=f"{spec.name} joint", kind=spec.kind, preparation=spec.preparation,
        workpiece_a=spec.workpiece_a, workpiece_b=spec.workpiece_b,
        gap_width_mm=spec.gap_width_mm, gap_depth_mm=spec.gap_depth_mm, corners=spec.corners_array,
        length_mm=spec.length_mm, T_world_joint=T, fill=fill, process=process, construction=construction,
        uncertainty=Uncertainties(), fill_side="+Y",
    )
    return elements, [JointDesign(key="joint", joint=joint, workpiece_a=spec.workpiece_a, workpiece_b=spec.workpiece_b)]


def generate(out_root: Path) -> list[Path]:
    written = []
    ifc_dir, usd_dir = out_root / "ifc_samples", out_root / "usd_scenes"
    for spec in all_samples():
        elements, joints = designs(spec)
        unit = "METRE" if spec.file_unit == "m" else "MILLIMETRE"
        ifc = ifc_dir / f"{spec.file_stem}.ifc"
        write_ifc(ifc, spec.file_stem, elements, joints, schema="IFC4", length_unit=unit)
        written.append(ifc)
        if spec.name in IFC4X3_ALSO:
            x3 = ifc_dir / f"{spec.file_stem}_ifc4x3.ifc"
            write_ifc(x3, spec.file_stem + "_ifc4x3", elements, joints, schema="IFC4X3", length_unit=unit)
            written.append(x3)
        usd = usd_dir / f"{spec.file_stem}.usda"
        write_usd(usd, read_ifc(ifc), meters_per_unit=1.0 if spec.file_unit == "m" else 0.001)
        written.append(usd)
    return written


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=ROOT, help="root folder to write ifc_samples/ and usd_scenes/ into")
    args = ap.parse_args(argv)
    for p in generate(args.out):
        print("wrote", p)
    return 0


if __name__ == "__main__":
    sys.exit(main())
