"""Excavator / backhoe kinematics: swing, boom, stick, and a bucket driven by its cylinder through
the four-bar bucket linkage (section 2.4). Dimensions are data (MachineDims); the preset is in the
size class of the CAT 430E IT backhoe loader used in the dissertation's experiments.

Frames (mm, z up): ``machine`` at the swing axis on the ground, x forward, z up. ``swung`` is
machine rotated by the swing angle about z. The boom, stick and bucket move in the swung x-z plane;
``stick`` has its origin at the boom-stick pin, x along the stick towards the bucket pin, y the pin
direction (the swung y), z = x cross y on the bucket-cylinder side. ``tooth``: origin at the tooth
tip, x from the bucket pin to the tip, y along the pin.

Bucket linkage in the stick x-z plane (a four-bar; Fig 2.21's "non-parallelogram" transmission):
ground link from the rocker pivot L to the bucket pin B (both on the stick); rocker L->J (the
side link, which carries the key marker); coupler J->K; bucket link B->K fixed to the bucket. The
bucket cylinder runs from C (on the stick) to J; its length is closed_mm + stroke. The cable
potentiometer measures the stroke.

Markers (all planar, face normal towards the camera side, -y): the stick marker on the stick, the
key marker on the rocker, the rotary marker (synchronous-belt design, 1:1 with the bucket, section
2.4.3) on its own shaft on the stick, and the bucket marker (for calibration only) on the bucket's
side behind the pin, where it never passes in front of the stick or key marker during the sweep.

Example::

    from bimadapt.localize.machine import BACKHOE_430E, MachinePose, forward
    st = forward(BACKHOE_430E, MachinePose(swing_deg=0, boom_deg=20, stick_deg=-90, stroke_mm=400))
    st.T_machine["tooth"][:3, 3]
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..frames import make_pose, pose_from_xyzabc, rot_y, rot_z


@dataclass(frozen=True)
class LinkageDims:
    """Bucket four-bar and cylinder, mm and deg, in the stick's x-z plane (x along the stick).

    rocker_pivot_mm: L (x, z); cylinder_base_mm: C (x, z); rocker_mm: |LJ|; coupler_mm: |JK|;
    bucket_link_mm: |BK|; bucket_link_deg: angle from the bucket's tooth direction (B->tip) to B->K;
    closed_mm / stroke_mm: cylinder length fully retracted and its stroke. The branch signs pick
    the assembly mode of the two circle intersections.
    """

    rocker_pivot_mm: tuple[float, float] = (2060.0, 150.0)
    cylinder_base_mm: tuple[float, float] = (460.0, 210.0)
    rocker_mm: float = 431.0
    coupler_mm: float = 348.0
    bucket_link_mm: float = 301.0
    bucket_link_deg: float = 100.0
    closed_mm: float = 1220.0
    stroke_mm: float = 710.0
    rocker_branch: int = -1
    coupler_branch: int = -1


@dataclass(frozen=True)
class MarkerMount:
    """Where a marker sits on its link: x, y, z mm and fixed-axis XYZ angles deg in the link frame."""

    link: str
    xyzabc: tuple[float, float, float, float, float, float]

    @property
    def T(self) -> np.ndarray:
        return pose_from_xyzabc(*self.xyzabc)


@dataclass(frozen=True)
class MachineDims:
    """One machine's dimensions, mm and deg.

    boom_pivot_mm: boom foot (x, z) in the swung frame; boom_mm, stick_mm: pin to pin;
    tooth_mm: bucket pin to tooth tip; ranges: (min, max) of swing, boom (from horizontal), stick
    (relative to the boom). mounts: marker name -> MarkerMount on 'stick', 'rocker', 'rotary'
    (turns with the bucket about rotary_axis_mm on the stick) or 'bucket'.
    """

    name: str
    boom_pivot_mm: tuple[float, float] = (1100.0, 1300.0)
    boom_mm: float = 3300.0
    stick_mm: float = 2300.0
    tooth_mm: float = 1050.0
    swing_range_deg: tuple[float, float] = (-90.0, 90.0)
    boom_range_deg: tuple[float, float] = (-20.0, 60.0)
    stick_range_deg: tuple[float, float] = (-150.0, -40.0)
    linkage: LinkageDims = field(default_factory=LinkageDims)
    rotary_axis_mm: tuple[float, float] = (1550.0, 0.0)
    mounts: tuple[tuple[str, MarkerMount], ...] = ()

    def mount(self, name: str) -> MarkerMount:
        for k, m in self.mounts:
            if k == name:
                return m
        raise KeyError(f"machine {self.name}: no marker mount {name!r}")


def _face(x, y, z):
    return (x, y, z, 90.0, 0.0, 0.0)  # marker z along -y, marker x along link x, marker y along link z


BACKHOE_430E = MachineDims(
    name="backhoe_430e_class",
    linkage=LinkageDims(),
    mounts=(
        ("stick", MarkerMount("stick", _face(950.0, -170.0, 0.0))),
        ("key", MarkerMount("rocker", _face(260.0, -140.0, 0.0))),
        ("rotary", MarkerMount("rotary", _face(0.0, -250.0, 0.0))),
        ("bucket", MarkerMount("bucket", _face(-400.0, -420.0, 0.0))),
    ),
)
"""Backhoe loader in the CAT 430E IT class: 3.3 m boom, 2.3 m stick, 1.05 m bucket radius.

Designed equivalent (the dissertation gives no dimensions): link lengths chosen so that the
bucket turns through 187 deg over the 710 mm cylinder stroke, monotonic, its local transmission
within 0.7x of its mean (no near-singular pose); found by a seeded search over link lengths.
"""

MACHINE_PRESETS = {"backhoe_430e": BACKHOE_430E}


@dataclass(frozen=True)
class MachinePose:
    """Joint state: swing, boom (from horizontal) and stick (relative to the boom) in deg; stroke mm."""

    swing_deg: float
    boom_deg: float
    stick_deg: float
    stroke_mm: float


@dataclass(frozen=True)
class LinkageState:
    """Solved linkage in the stick x-z plane: points J, K (mm), rocker angle and bucket angle (deg)."""

    J: np.ndarray
    K: np.ndarray
    rocker_deg: float
    bucket_deg: float


def _circles(p0, r0, p1, r1, branch: int):
    d = np.subtract(p1, p0)
    L = float(np.hypot(*d))
    if L < 1e-9 or L > r0 + r1 or L < abs(r0 - r1):
        return None
    a = (r0**2 - r1**2 + L**2) / (2 * L)
    h = math.sqrt(max(r0**2 - a**2, 0.0))
    m = np.asarray(p0) + a * d / L
    perp = np.array([-d[1], d[0]]) / L
    return m + branch * h * perp


def solve_linkage(dims: MachineDims, stroke_mm: float) -> LinkageState | None:
    """Bucket linkage for a cylinder stroke (mm); None where the linkage cannot assemble."""
    lk = dims.linkage
    B = np.array([dims.stick_mm, 0.0])
    L = np.asarray(lk.rocker_pivot_mm, float)
    C = np.asarray(lk.cylinder_base_mm, float)
    J = _circles(C, lk.closed_mm + stroke_mm, L, lk.rocker_mm, lk.rocker_branch)
    if J is None:
        return None
    K = _circles(J, lk.coupler_mm, B, lk.bucket_link_mm, lk.coupler_branch)
    if K is None:
        return None
    rocker = math.degrees(math.atan2(J[1] - L[1], J[0] - L[0]))
    bk = math.degrees(math.atan2(K[1] - B[1], K[0] - B[0]))
    return LinkageState(J, K, rocker, bk - lk.bucket_link_deg)


def _in_plane(x, z, angle_deg) -> np.ndarray:
    """Pose in a link's x-z plane: origin (x, 0, z), x axis turned by angle_deg from x towards z."""
    return make_pose(rot_y(-angle_deg), [x, 0.0, z])


@dataclass(frozen=True)
class MachineState:
    """Frames of a posed machine: T_machine[name] (4, 4) mm for 'swung', 'stick', 'rocker', 'rotary',
    'bucket', 'tooth' and every mounted marker; T_stick[name] the same relative to the stick."""

    pose: MachinePose
    linkage: LinkageState
    T_machine: dict
    T_stick: dict


def forward(dims: MachineDims, pose: MachinePose) -> MachineState:
    """Forward kinematics; ValueError naming the field if the pose is out of range or cannot assemble."""
    lk = solve_linkage(dims, pose.stroke_mm)
    if not 0.0 <= pose.stroke_mm <= dims.linkage.stroke_mm or lk is None:
        raise ValueError(f"stroke_mm: {pose.stroke_mm} outside the assemblable 0..{dims.linkage.stroke_mm} of {dims.name}")
    T_m_sw = make_pose(rot_z(pose.swing_deg))
    bx, bz = dims.boom_pivot_mm
    T_sw_boom = _in_plane(bx, bz, pose.boom_deg)
    T_boom_stick = _in_plane(dims.boom_mm, 0.0, pose.stick_deg)
    T_m_stick = T_m_sw @ T_sw_boom @ T_boom_stick
    L = dims.linkage.rocker_pivot_mm
    Ts = {
        "rocker": _in_plane(L[0], L[1], lk.rocker_deg),
        "rotary": _in_plane(dims.rotary_axis_mm[0], dims.rotary_axis_mm[1], lk.bucket_deg),
        "bucket": _in_plane(dims.stick_mm, 0.0, lk.bucket_deg),
    }
    Ts["tooth"] = Ts["bucket"] @ make_pose(t=[dims.tooth_mm, 0.0, 0.0])
    Ts["stick"] = np.eye(4)
    for name, mnt in dims.mounts:
        Ts[name + "_marker"] = Ts[mnt.link] @ mnt.T
    Tm = {"swung": T_m_sw, **{k: T_m_stick @ v for k, v in Ts.items()}}
    return MachineState(pose, lk, Tm, Ts)


def stroke_range(dims: MachineDims, samples: int = 201) -> tuple[float, float, float, float]:
    """(stroke_min, stroke_max, bucket_min_deg, bucket_max_deg) over the assemblable stroke."""
    s = np.linspace(0.0, dims.linkage.stroke_mm, samples)
    b = [solve_linkage(dims, v) for v in s]
    ok = [i for i, v in enumerate(b) if v is not None]
    if not ok:
        raise ValueError(f"machine {dims.name}: linkage never assembles")
    ang = [b[i].bucket_deg for i in ok]
    return float(s[ok[0]]), float(s[ok[-1]]), float(min(ang)), float(max(ang))


def transmission(dims: MachineDims, stroke_mm: float, h: float = 0.5) -> dict:
    """Local derivatives at a stroke: d(bucket)/d(stroke) deg/mm, d(bucket)/d(rocker) deg/deg, and
    the tooth's lever |B->tip| mm; the resolution figures of sections 2.4.4-2.4.5."""
    a, b = solve_linkage(dims, stroke_mm - h), solve_linkage(dims, stroke_mm + h)
    dbucket = b.bucket_deg - a.bucket_deg
    drocker = b.rocker_deg - a.rocker_deg
    return {"dbucket_dstroke_deg_per_mm": dbucket / (2 * h), "dbucket_drocker": dbucket / drocker, "tooth_lever_mm": dims.tooth_mm}


def machine_from_dict(d: dict, source: str = "machine") -> MachineDims:
    """MachineDims from a rig's machine object: {"preset": NAME} with optional overrides of any
    field (linkage fields in a nested "linkage" object; mounts as {name: {"link", "xyzabc"}})."""
    from .errors import RigFileError

    if not isinstance(d, dict):
        raise RigFileError(f"{source}: machine must be an object")
    base = MACHINE_PRESETS.get(d.get("preset", "backhoe_430e"))
    if base is None:
        raise RigFileError(f"{source}: unknown machine preset {d.get('preset')!r} (known: {sorted(MACHINE_PRESETS)})")
    import dataclasses

    kw = {}
    try:
        for f in dataclasses.fields(MachineDims):
            if f.name in d and f.name not in ("linkage", "mounts"):
                v = d[f.name]
                kw[f.name] = tuple(float(x) for x in v) if isinstance(v, list) else (float(v) if f.name != "name" else str(v))
        if "linkage" in d:
            lk = dataclasses.replace(base.linkage, **{k: (tuple(float(x) for x in v) if isinstance(v, list) else (int(v) if "branch" in k else float(v))) for k, v in d["linkage"].items()})
            kw["linkage"] = lk
        if "mounts" in d:
            mounts = dict(base.mounts)
            for k, v in d["mounts"].items():
                if v["link"] not in ("stick", "rocker", "rotary", "bucket"):
                    raise RigFileError(f"{source}: mount {k!r} on unknown link {v['link']!r}")
                mounts[k] = MarkerMount(v["link"], tuple(float(x) for x in v["xyzabc"]))
            kw["mounts"] = tuple(mounts.items())
        dims = dataclasses.replace(base, **kw)
    except (TypeError, ValueError, KeyError) as e:
        raise RigFileError(f"{source}: bad machine dimensions ({e!r})") from None
    lo, hi, _, _ = stroke_range(dims)
    if hi - lo < 0.5 * dims.linkage.stroke_mm:
        raise RigFileError(f"{source}: the bucket linkage of {dims.name} assembles over only {lo:.0f}..{hi:.0f} mm of its {dims.linkage.stroke_mm:.0f} mm stroke")
    return dims
