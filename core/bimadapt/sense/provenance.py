"""What a scan records of where it came from: the profiler that took it, the joint it was taken of.

``adapt`` asks both before anything runs: :func:`sensor_of` gives the scan's ProfilerSpec (the one
given, else its ``meta.sensor``), :func:`scan_belongs_to` refuses a scan of another joint, or one
whose profiles lie beyond the joint's ends, and warns of a scan that records neither.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..errors import ScanFileError

if TYPE_CHECKING:
    from ..model.scene import Joint


def sensor_of(scan, spec=None):
    """The ProfilerSpec of a scan: ``spec`` if given (a ProfilerSpec, a preset name, a SPEC.json path
    or a dict of fields), else the one its ``meta.sensor`` describes: the profiler's full spec, or a
    preset's name (alone, or with fields that make a variant of the preset).

    Raises SensorSpecError (naming the scan) when the scan records no sensor or an unusable one.
    """
    from ..errors import SensorSpecError
    from ..hardware.profiler import sensor_from, spec_from_dict

    if spec is not None:
        return sensor_from(spec)
    where = scan.source or "scan"
    recorded = scan.meta.get("sensor") or {}
    if not recorded:
        raise SensorSpecError(f"{where}: the scan does not record its sensor (meta.sensor is empty); "
                              "give the sensor (--sensor NAME|SPEC.json)")
    return spec_from_dict(recorded, where=f"{where}: meta.sensor")


STATION_MARGIN_MM = 50.0
"""How far beyond the designed joint's ends (mm, along the joint) a profile's scan plane may cross
the joint's axis: a scan reaching further was not taken along this joint (or its poses are not in
the model's frame), and ``adapt`` refuses it."""


def scan_belongs_to(scan, joint: Joint, model_path=None) -> list[str]:
    """Check that ``scan`` was taken of ``joint``; returns the warnings (empty: none).

    Refused (ScanFileError, one line): a scan whose ``meta.joint`` records another joint; a profile
    whose scan plane crosses the joint's axis more than STATION_MARGIN_MM beyond its 0..length_mm.
    Warned: a scan that records no joint (taken to be of ``joint``), or another model file name.
    """
    where = scan.source or "scan"
    recorded, model = scan.meta.get("joint"), scan.meta.get("model")
    name = Path(str(model_path)).name if model_path else None
    if recorded is not None and str(recorded) != joint.id:
        of = f" of model {model}" if model else ""
        raise ScanFileError(f"{where}: was taken of joint {recorded}{of}, not of joint {joint.id}"
                            + (f" of model {name}" if name else ""))
    warnings = []  # named by the scan's file name: a reproducible plan.json holds no folder
    if recorded is None:
        warnings.append(f"{Path(where).name} does not record which joint it was taken of (meta.joint); "
                        f"it is taken to be of joint {joint.id}")
    elif model and name and str(model) != name:
        warnings.append(f"{Path(where).name} was recorded on model {model}, not {name} (same joint id {joint.id})")
    if scan.n_profiles:
        g, o = joint.direction, joint.T_world_joint[:3, 3]
        n, e = scan.poses[:, :3, 1], scan.poses[:, :3, 3]
        along = n @ g
        cross = np.abs(along) > 1e-6  # the scan plane crosses the axis; else the emitter's projection
        s = (e - o) @ g
        s[cross] = np.einsum("pi,pi->p", e[cross] - o, n[cross]) / along[cross]
        beyond = (s < -STATION_MARGIN_MM) | (s > joint.length_mm + STATION_MARGIN_MM)
        if beyond.any():
            i = int(np.argmax(beyond))
            raise ScanFileError(f"{where}: profile {i} lies at station {s[i]:.1f} mm ({int(beyond.sum())} of "
                                f"{scan.n_profiles} profiles beyond), outside joint {joint.id}'s 0..{joint.length_mm:g} mm "
                                f"plus the {STATION_MARGIN_MM:g} mm margin")
    return warnings
