"""The perceived joint, profile by profile: the designed corners moved by the workpiece fits.

For profile i the fit of workpiece A (B) is the in-plane pose that maps A's (B's) designed section
onto the data; it moves the designed corners p1, p2 (p3, p4), expressed in the profile's scan plane,
to the perceived ones. Lifted to 3D with the recorded sensor pose they give the joint of eqs
4.1-4.14 (``joint.profile.profile_geometry``) in the scan's (robot's) frame, with its uncertainty
propagated from the fits' covariances, and four flags:

- NO_FIT: a workpiece could not be fitted (no data, a scan that does not see the joint);
- MISMATCH: the fit does not explain the data (residual or inlier share), or the perceived gap is
  not a gap (closed, inverted, or wider than the search allowed): a gross mismatch;
- UNCERTAIN: the perception uncertainty (2 sigma) exceeds the process tolerances: the robot must
  not fill this profile on this evidence;
- UNTRUSTED: the fit's own evidence does not support it to the accuracy a trusted profile must have
  (``trust_bounds``: what the joint's process needs): its 2-sigma beyond them, or points near the
  joint that the posed sections leave unexplained. The planner bridges it from its neighbours (or
  splits the joint); it is never a direct estimate. Each such profile carries its typed reasons
  (``Doubt``, ``PerceivedJoint.doubts``);
- DEVIATION: the as-built deviates from the design beyond the construction tolerances. A quality
  verdict for the project, never a reason to refuse: adapting to it is the point.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

from ..decompose.expected import station_of  # noqa: F401 (its home is the expected views)
from ..match.types import apply_poses
from ..model.scene import Joint
from .profile import ProfileGeometry, profile_geometry

NO_FIT, MISMATCH, UNCERTAIN, DEVIATION, UNTRUSTED = 1, 2, 4, 8, 16
FLAG_NAMES = {NO_FIT: "no fit", MISMATCH: "gross mismatch", UNCERTAIN: "uncertain beyond process tolerances",
              DEVIATION: "as-built beyond construction tolerances", UNTRUSTED: "not trusted on its own evidence"}


class Doubt(enum.IntFlag):
    """Why a fitted profile is UNCERTAIN or UNTRUSTED (``PerceivedJoint.doubts``, a bit mask per
    profile): typed, so that a gate, the planner or a test reads the code, never the message."""

    PROCESS_POSITION = 1
    """UNCERTAIN: the gap centre's 2-sigma (the sensor pose's part included) exceeds the process
    position tolerance."""
    PROCESS_ANGLE = 2
    """UNCERTAIN: the opening angle's 2-sigma exceeds the process orientation tolerance."""
    POSITION = 4
    """UNTRUSTED: the fits' 2-sigma of the gap centre exceeds ``PerceptionChecks.trust_position_mm``
    (the sensor pose's part, common to the whole scan and unobservable in a profile, left out)."""
    WIDTH = 8
    """UNTRUSTED: the width's 2-sigma exceeds ``PerceptionChecks.trust_width_mm``."""
    UNEXPLAINED = 16
    """UNTRUSTED: more than ``PerceptionChecks.max_unexplained`` points near the joint lie off every
    posed section (joint.evidence): a fit settled on the wrong face end, an unseen bevel foot
    pinned against the wrong returns, something on the joint the design lacks."""
    UNSEEN = 32
    """Recorded, no flag: neither fill-side corner has a return within an edge break's reach
    (joint.evidence): both ends of the opening are inferred (e.g. a tee whose web and plate corners
    both lie in shadow). Since the occlusion test follows the camera's line of sight, such profiles
    are fitted within the bounds (docs/perception.md), so it no longer makes a profile UNTRUSTED."""


UNCERTAIN_DOUBTS = Doubt.PROCESS_POSITION | Doubt.PROCESS_ANGLE
UNTRUSTED_DOUBTS = Doubt.POSITION | Doubt.WIDTH | Doubt.UNEXPLAINED


DEFAULT_TRUST_POSITION_MM, DEFAULT_TRUST_WIDTH_MM = 0.25, 0.3
"""Issue 13's bounds (Gocator 2350 at 500 mm): no profile delivered as usable and unflagged with a
gap-centre error over 0.25 mm or a width error over 0.3 mm. The trust bounds where a joint states
no finite process tolerance; they are what ``trust_bounds`` gives a 4 mm joint at +-1 mm, +-15 %."""


@dataclass(frozen=True)
class PerceptionChecks:
    """Thresholds of the flags that are not tolerances from the model.

    coverage: the sigma multiple compared with the process tolerances (2 = about 95 %).
    max_rms_sigmas: a fit whose RMS residual exceeds this many sensor sigmas (plus ``rms_floor_mm``)
    does not explain its data. min_inlier_share: the least share of a workpiece's points that must
    support its fit.
    """

    coverage: float = 2.0
    max_rms_sigmas: float = 6.0
    rms_floor_mm: float = 0.05
    min_inlier_share: float = 0.5
    trust_position_mm: float | None = None
    trust_width_mm: float | None = None
    """The accuracy a trusted profile must have: ``coverage`` x its fits' sigma beyond either makes
    it UNTRUSTED. None: what the joint's process needs (``trust_bounds``), and where the joint
    states no finite tolerance, issue 13's figures (DEFAULT_TRUST_POSITION_MM / _WIDTH_MM)."""
    trust_position_share: float = 0.5
    """The share of the process position tolerance a profile's own fit may take (``trust_bounds``)."""
    unexplained_mm: float = 0.15
    unexplained_sigmas: float = 7.0
    unexplained_near_mm: float = 10.0
    max_unexplained: int = 5
    """A profile with more than ``max_unexplained`` points within ``unexplained_near_mm`` of a
    fill-side corner (beyond an edge break's reach) lying more than ``unexplained_mm`` and
    ``unexplained_sigmas`` sensor sigmas off every posed section is UNTRUSTED (joint.evidence; 0.15
    mm is 7 sigma of a Gocator's range noise and beyond the waviness of a finished face)."""


@dataclass(frozen=True, eq=False)
class PerceivedJoint:
    """The joint as perceived at each of P profiles, in the scan's frame (mm, degrees).

    stations_mm : (P,) station of each profile along the designed joint.
    poses : (P, 4, 4) T_world_sensor. fits : (P, 2, 3) the (x, z, theta) fits of A and B;
    covariances : (P, 2, 3, 3). corners_sensor : (P, 4, 2) perceived p1..p4 in each scan plane;
    corners : (P, 4, 3) the same in the world. designed_sensor : (P, 4, 2) the designed corners in each
    scan plane. geometry : ProfileGeometry over the P profiles (eqs 4.1-4.14, world).
    sigma_lateral_mm / sigma_depth_mm / sigma_width_mm / sigma_angle_deg : (P,) 1-sigma of the gap
    centre across and along the opening normal, of the width, and of the opening's angle.
    deviation_mm / deviation_deg : (P,) as-built gap centre and opening angle against the design.
    flags : (P,) int bit mask of NO_FIT | MISMATCH | UNCERTAIN | DEVIATION; messages : per profile.
    rms_mm, inliers, n_points : (P, 2) per workpiece fit.
    """

    joint_id: str
    method: str
    stations_mm: np.ndarray
    poses: np.ndarray
    fits: np.ndarray
    covariances: np.ndarray
    corners_sensor: np.ndarray
    corners: np.ndarray
    designed_sensor: np.ndarray
    geometry: ProfileGeometry
    sigma_lateral_mm: np.ndarray
    sigma_depth_mm: np.ndarray
    sigma_width_mm: np.ndarray
    sigma_angle_deg: np.ndarray
    deviation_mm: np.ndarray
    deviation_deg: np.ndarray
    flags: np.ndarray
    messages: tuple
    rms_mm: np.ndarray
    inliers: np.ndarray
    n_points: np.ndarray
    seconds: np.ndarray
    table_bytes: int = 0
    fit_seconds: np.ndarray | None = None
    """(P,) the fit alone per profile (s); ``seconds`` is the whole perception of each profile: its
    expected view, the fit and its share of the joint model."""
    cpu_seconds: np.ndarray | None = None
    """(P,) the thread CPU time of ``seconds`` (s; the joint model's share in wall time)."""
    views_cast: int = 0
    """How many expected views were ray cast (the rest were shared)."""
    doubts: np.ndarray | None = None
    """(P,) int bit mask of ``Doubt``: why a profile is UNCERTAIN or UNTRUSTED (0 where neither)."""
    unexplained: np.ndarray | None = None
    """(P,) int, the points near the joint that no posed section explains (joint.evidence)."""
    corner_points: np.ndarray | None = None
    """(P, 2) the profile's points within an edge break's reach of the perceived p1 and p3."""
    edge_break_mm: np.ndarray | None = None
    """(P, 2) how far from p1 and p3 the returns of an edge break the design lacks reach (mm)."""
    sigma_fit_lateral_mm: np.ndarray | None = None
    """(P,) the part of ``sigma_lateral_mm`` that the fits give (without the sensor pose's)."""

    @property
    def n_profiles(self) -> int:
        return int(len(self.stations_mm))

    @property
    def ok(self) -> np.ndarray:
        """(P,) profiles usable for planning: fitted and not a gross mismatch."""
        return (self.flags & (NO_FIT | MISMATCH)) == 0

    @property
    def direct(self) -> np.ndarray:
        """(P,) profiles perceived directly: usable, neither UNCERTAIN nor UNTRUSTED."""
        return (self.flags & (NO_FIT | MISMATCH | UNCERTAIN | UNTRUSTED)) == 0

    def flag_names(self, i: int) -> list[str]:
        return [n for f, n in FLAG_NAMES.items() if self.flags[i] & f]


def trust_bounds(joint: Joint, checks: PerceptionChecks = PerceptionChecks()) -> tuple[float, float]:
    """(gap centre mm, width mm): the accuracy (as ``checks.coverage`` x sigma) a profile's own fit
    must have to be taken directly, from what the joint's process needs (docs/perception.md):

    - gap centre: ``trust_position_share`` (0.5) of the process position tolerance (the
      ProcessTolerances pset's Position, tool to joint); the rest is the robot's: its
      repeatability, the sensor pose, the path;
    - width: the width error that moves the fill's section area by the process volume tolerance
      (FillVolume, %): the fill's depth follows its width (FillTask DepthToWidthRatio), so its area
      goes as the width squared, dA / A = 2 dw / w, and dw = volume / 100 x w / 2 at the designed
      gap width w.

    A 4 mm joint at +-1 mm and +-15 % gets 0.5 mm / 0.3 mm. An explicit ``checks.trust_position_mm``
    / ``trust_width_mm`` wins; a tolerance that is not finite and positive gives issue 13's figures
    (DEFAULT_TRUST_POSITION_MM, DEFAULT_TRUST_WIDTH_MM).
    """
    pt = getattr(joint, "process", None)
    pos, width = checks.trust_position_mm, checks.trust_width_mm
    if pos is None:
        p = pt.position_mm.half_width if pt is not None else float("nan")
        pos = checks.trust_position_share * p if np.isfinite(p) and p > 0 else DEFAULT_TRUST_POSITION_MM
    if width is None:
        v = pt.volume_pct.half_width if pt is not None else float("nan")
        w = float(getattr(joint, "gap_width_mm", float("nan")))
        width = 0.5 * v / 100.0 * w if np.isfinite(v) and v > 0 and np.isfinite(w) and w > 0 else DEFAULT_TRUST_WIDTH_MM
    return float(pos), float(width)


def designed_corners_in_scan_plane(joint: Joint, T_world_sensor) -> np.ndarray:
    """(4, 2) the designed corners p1..p4 where the joint crosses the scan plane, sensor (x, z) mm.

    The designed corner lines run along g; each is cut with the sensor's x-z plane.
    """
    return designed_corners_in_scan_planes(joint, np.asarray(T_world_sensor, dtype=np.float64)[None],
                                           "T_world_sensor")[0]


def designed_corners_in_scan_planes(joint: Joint, poses, name: str = "poses") -> np.ndarray:
    """(P, 4, 2) ``designed_corners_in_scan_plane`` for each of poses (P, 4, 4) T_world_sensor, at once."""
    T = np.asarray(poses, dtype=np.float64).reshape(-1, 4, 4)
    n = T[:, :3, 1]
    g = joint.direction
    base = joint.corners_world(0.0)
    denom = n @ g
    if np.any(np.abs(denom) < 1e-9):
        raise ValueError(f"{name}: the scan plane is parallel to the joint")
    s = np.einsum("pki,pi->pk", T[:, None, :3, 3] - base[None], n) / denom[:, None]
    pts = base[None] + s[..., None] * g
    # rigid inverse: R^T (p - t)
    local = np.einsum("pji,pkj->pki", T[:, :3, :3], pts - T[:, None, :3, 3])
    return local[..., [0, 2]]


def lap_seam_corners(corners, covariances, designed):
    """A lap's p1 and p2 from the observable seam (docs/metadata.md, "Lap joints").

    The lower plate A is seen as a face only: where along it the joint lies, A's points cannot say.
    The seam can: the upper plate B's edge (its root corner p4, placed by B's fit) projected onto
    A's fitted face is p2, and p1 is the point on that face at the designed distance |p1 - p2| from
    it, measured along the face, on the designed side. Its uncertainty: along A's face normal from
    A's fit (its p1's variance along the normal), along the face from B's edge (p4's variance along
    the face).

    corners : (P, 4, 2) p1..p4 moved by the fits (p1, p2 by A's, p3, p4 by B's), sensor (x, z) mm;
    covariances : (P, 4, 2, 2); designed : (P, 4, 2) the designed corners in the same planes.
    Returns the corners and covariances with p1, p2 replaced.
    """
    cs = np.array(corners, dtype=np.float64, copy=True)
    cc = np.array(covariances, dtype=np.float64, copy=True)
    d = np.linalg.norm(designed[:, 0] - designed[:, 1], axis=1)  # (P,) designed seam distance
    u = cs[:, 0] - cs[:, 1]  # A's face direction, from the root towards p1
    u = u / np.linalg.norm(u, axis=1, keepdims=True)
    n = np.column_stack([-u[:, 1], u[:, 0]])
    root = cs[:, 3] + np.einsum("pi,pi->p", cs[:, 1] - cs[:, 3], n)[:, None] * n  # B's edge on A's face
    var_n = np.einsum("pi,pij,pj->p", n, cc[:, 0], n)
    var_n2 = np.einsum("pi,pij,pj->p", n, cc[:, 1], n)
    var_u = np.einsum("pi,pij,pj->p", u, cc[:, 3], u)
    nn, uu = np.einsum("pi,pj->pij", n, n), np.einsum("pi,pj->pij", u, u)
    cs[:, 1] = root
    cs[:, 0] = root + d[:, None] * u
    cc[:, 0] = var_n[:, None, None] * nn + var_u[:, None, None] * uu
    cc[:, 1] = var_n2[:, None, None] * nn + var_u[:, None, None] * uu
    return cs, cc


def perceived_joint(joint: Joint, poses, fits, covariances, statuses, rms_mm=None, inliers=None, n_points=None,
                    sensor_sigma_mm: float = 0.02, method: str = "", seconds=None,
                    checks: PerceptionChecks = PerceptionChecks(), pose_sigma_mm: float = 0.0,
                    pose_sigma_deg: float = 0.0, min_width_mm: float = 0.0, section_sigma_mm: float = 0.0,
                    unexplained=None, edge_break_mm=None, edge_break_shares=(0.0, 0.0), corner_points=None,
                    covered=None) -> PerceivedJoint:
    """Assemble the perceived joint of P profiles from the per-profile workpiece fits.

    poses : (P, 4, 4) T_world_sensor; fits : (P, 2, 3) (x, z, theta) of A and B; covariances :
    (P, 2, 3, 3) (NaN when the method gives none); statuses : (P, 2) True when the fit succeeded;
    rms_mm / inliers / n_points : (P, 2) fit quality (optional).
    pose_sigma_mm / pose_sigma_deg : 1-sigma error of each recorded sensor pose (robot repeatability,
    hand-eye calibration), isotropic; it moves the whole profile, so it adds to the gap centre's
    uncertainty (by sigma_mm and by range x sigma_rad) but not to the width.
    min_width_mm : a perceived opening narrower than this (what the sensor resolves as a gap, e.g.
    two point spacings) is not the designed joint seen but something lying over it: a mismatch.
    section_sigma_mm : 1-sigma of each fill-side corner's position that no fit's covariance holds:
    the designed section's own model error at the corner (an edge break or waviness the design
    lacks), systematic along the joint; isotropic, independent per corner, added to p1's and p3's.
    unexplained : (P,) int, points near the joint off every posed section (joint.evidence).
    edge_break_mm : (P, 2) how far the edge breaks' returns reach from p1 and p3 (joint.evidence).
    corner_points : (P, 2) int, the returns within an edge break's reach of p1 and p3; none at
    both: Doubt.UNSEEN (recorded, no flag).
    covered : (P,) bool, most returns lie in front of the designed faces beyond the search's depth
        reach (joint.evidence.in_front_share): the message of a profile with no fit says that
        something covers the joint.
    edge_break_shares : (common, own): the larger break b of the two gives the fill-side corners a
    systematic 1-sigma along the opening of common x b, shared by both (it moves the gap centre,
    not the width), and own x b each, independent (in quadrature with ``section_sigma_mm``): the
    sharp corner lies somewhere under its break, and a break on one side moves the other's face
    end too where an occlusion brackets it (a tee's plate edge at the web).
    """
    poses = np.asarray(poses, dtype=np.float64)
    P = len(poses)
    fits = np.asarray(fits, dtype=np.float64).reshape(P, 2, 3)
    cov = np.asarray(covariances, dtype=np.float64).reshape(P, 2, 3, 3)
    ok_fit = np.asarray(statuses, dtype=bool).reshape(P, 2)
    rms = np.full((P, 2), np.nan) if rms_mm is None else np.asarray(rms_mm, dtype=np.float64).reshape(P, 2)
    inl = np.zeros((P, 2), int) if inliers is None else np.asarray(inliers).reshape(P, 2)
    npt = np.zeros((P, 2), int) if n_points is None else np.asarray(n_points).reshape(P, 2)

    stations = (poses[:, :3, 3] - joint.T_world_joint[:3, 3]) @ joint.direction
    designed = designed_corners_in_scan_planes(joint, poses)
    # p1, p2 move with A's fit, p3, p4 with B's
    wk = np.array([0, 0, 1, 1])
    cs, ccov = apply_poses(fits[:, wk], designed, cov[:, wk])
    if joint.kind == "lap":
        cs, ccov = lap_seam_corners(cs, ccov, designed)
    local = np.zeros((P, 4, 4))
    local[..., 0], local[..., 2], local[..., 3] = cs[..., 0], cs[..., 1], 1.0
    world = np.einsum("pij,pkj->pki", poses, local)[..., :3]
    geom = profile_geometry(world, sense_normal=poses[:, :3, 1], depth_to_width=joint.fill.depth_to_width)

    # uncertainty in the scan plane (x, z): gap centre, width and opening angle
    t = cs[:, 2] - cs[:, 0]
    w = np.linalg.norm(t, axis=1)
    that = t / np.where(w > 0, w, 1.0)[:, None]
    nhat = np.column_stack([-that[:, 1], that[:, 0]])
    # the section's own model error, along the opening: per corner (independent) and the edge
    # break's, which moves both face ends alike (the centre, not the width)
    brk = np.zeros((P, 2)) if edge_break_mm is None else np.asarray(edge_break_mm, dtype=np.float64).reshape(P, 2)
    tt = np.einsum("pi,pj->pij", that, that)
    bmax = np.max(np.nan_to_num(brk), axis=1)[:, None, None]
    c13 = ccov[:, 0] + ccov[:, 2] + 2.0 * (section_sigma_mm ** 2 + (edge_break_shares[1] * bmax) ** 2) * tt
    fit_cov = 0.25 * c13 + (edge_break_shares[0] * bmax) ** 2 * tt
    rng = np.linalg.norm(0.5 * (cs[:, 0] + cs[:, 2]), axis=1)
    pose_var = pose_sigma_mm ** 2 + (rng * np.radians(pose_sigma_deg)) ** 2
    centre_cov = fit_cov + pose_var[:, None, None] * np.eye(2)
    sig_fit_pos = np.sqrt(np.maximum(np.einsum("pi,pij,pj->p", that, fit_cov, that),
                                     np.einsum("pi,pij,pj->p", nhat, fit_cov, nhat)))
    sig_fit_lat = np.sqrt(np.einsum("pi,pij,pj->p", that, fit_cov, that))
    sig_lat = np.sqrt(np.einsum("pi,pij,pj->p", that, centre_cov, that))
    sig_dep = np.sqrt(np.einsum("pi,pij,pj->p", nhat, centre_cov, nhat))
    sig_w = np.sqrt(np.einsum("pi,pij,pj->p", that, c13, that))
    sig_ang = np.degrees(np.sqrt(np.einsum("pi,pij,pj->p", nhat, c13, nhat)) / np.where(w > 0, w, np.nan))
    sig_ang = np.sqrt(sig_ang ** 2 + pose_sigma_deg ** 2)

    # deviation from the design, in the scan plane
    dcentre = 0.5 * (cs[:, 0] + cs[:, 2]) - 0.5 * (designed[:, 0] + designed[:, 2])
    dev_mm = np.linalg.norm(dcentre, axis=1)
    td = designed[:, 2] - designed[:, 0]
    ang = np.degrees(np.arctan2(td[:, 0] * t[:, 1] - td[:, 1] * t[:, 0], np.einsum("pi,pi->p", td, t)))

    unexp = np.zeros(P, np.int64) if unexplained is None else np.asarray(unexplained, dtype=np.int64).reshape(P)
    seen = None if corner_points is None else np.asarray(corner_points, dtype=np.int64).reshape(P, 2)
    unseen = np.zeros(P, bool) if seen is None else np.all(seen == 0, axis=1)
    flags, doubts, messages = _flags(joint, checks, sensor_sigma_mm, min_width_mm, ok_fit, rms, inl, npt,
                                     geom.width_opening, np.einsum("pi,pi->p", t, td), sig_lat, sig_dep, sig_ang,
                                     dev_mm, ang, sig_fit_pos, sig_w, unexp, unseen,
                                     np.zeros(P, bool) if covered is None else np.asarray(covered, dtype=bool).reshape(P))
    secs = np.zeros(P) if seconds is None else np.asarray(seconds, dtype=np.float64)
    return PerceivedJoint(
        joint_id=joint.id, method=method, stations_mm=stations, poses=poses, fits=fits, covariances=cov,
        corners_sensor=cs, corners=world, designed_sensor=designed, geometry=geom,
        sigma_lateral_mm=sig_lat, sigma_depth_mm=sig_dep, sigma_width_mm=sig_w, sigma_angle_deg=sig_ang,
        deviation_mm=dev_mm, deviation_deg=ang, flags=flags, messages=tuple(messages), rms_mm=rms,
        inliers=inl, n_points=npt, seconds=secs, doubts=doubts, unexplained=unexp, sigma_fit_lateral_mm=sig_fit_lat,
        edge_break_mm=brk, corner_points=seen,
    )


def _flags(joint: Joint, checks: PerceptionChecks, sensor_sigma_mm, min_width_mm, ok_fit, rms, inl, npt, width,
           t_dot_td, sig_lat, sig_dep, sig_ang, dev_mm, ang, sig_fit_pos, sig_w, unexplained, unseen, covered):
    """(P,) flags, (P,) Doubt masks and P messages of ``perceived_joint``: every test on all profiles
    at once, the message text only where one fails. ok_fit, rms, inl, npt : (P, 2); the others (P,)."""
    P = len(width)
    pt, ct = joint.process, joint.construction
    max_rms = checks.max_rms_sigmas * sensor_sigma_mm + checks.rms_floor_mm
    fitted = ok_fit.all(axis=1)
    with np.errstate(invalid="ignore"):
        bad_rms = np.isfinite(rms) & (rms > max_rms)
    share = np.where(npt > 0, inl / np.maximum(npt, 1), 1.0)
    poor = bad_rms.any(axis=1) | (share < checks.min_inlier_share).any(axis=1)
    # the opening must be a gap: p3 beyond p1 along the designed opening, not closed
    closed = ~(np.isfinite(width) & (t_dot_td > 0))
    with np.errstate(invalid="ignore"):
        narrow = ~closed & (width < min_width_mm)
        pos_lim, ang_lim = pt.position_mm.half_width, pt.orientation_deg.half_width
        sig_pos = np.where(sig_dep > sig_lat, sig_dep, sig_lat)  # as max(sig_lat, sig_dep)
        cov_ok = np.isfinite(sig_lat) & np.isfinite(sig_ang)
        d_pos = cov_ok & (checks.coverage * sig_pos > pos_lim)
        d_ang = cov_ok & (checks.coverage * sig_ang > ang_lim)
        uncertain = d_pos | d_ang
        trust_pos, trust_w = trust_bounds(joint, checks)
        t_pos = cov_ok & (checks.coverage * sig_fit_pos > trust_pos)
        t_w = np.isfinite(sig_w) & (checks.coverage * sig_w > trust_w)
        t_unexp = unexplained > checks.max_unexplained
        gw, ad = ct.gap_width_mm, ct.angle_deg
        deviates = (~((gw.lower <= width) & (width <= gw.upper)) | (dev_mm > ct.position_mm.upper)
                    | ~((ad.lower <= ang) & (ang <= ad.upper)))
    flags = np.where(fitted, 0, NO_FIT).astype(np.int64)
    flags |= np.where(fitted & (poor | closed | narrow), MISMATCH, 0)
    flags |= np.where(fitted & uncertain, UNCERTAIN, 0)
    flags |= np.where(fitted & deviates, DEVIATION, 0)
    doubts = np.zeros(P, np.int64)
    for bit, hit in ((Doubt.PROCESS_POSITION, d_pos), (Doubt.PROCESS_ANGLE, d_ang), (Doubt.POSITION, t_pos),
                     (Doubt.WIDTH, t_w), (Doubt.UNEXPLAINED, t_unexp), (Doubt.UNSEEN, unseen)):
        doubts |= np.where(fitted & hit, int(bit), 0)
    flags |= np.where((doubts & int(UNTRUSTED_DOUBTS)) > 0, UNTRUSTED, 0)
    messages = [""] * P
    for i in np.flatnonzero(flags):
        why = []
        if not fitted[i]:
            why.append("no fit of " + " and ".join(n for n, okk in zip(("A", "B"), ok_fit[i]) if not okk))
            if covered[i]:
                why.append("most returns lie in front of the designed faces: something covers the joint")
        else:
            if poor[i]:
                worst = np.nanmax(rms[i]) if np.isfinite(rms[i]).any() else float("nan")
                why.append(f"fit residual {worst:.3g} mm / inlier share {share[i].min():.2f}")
            if closed[i]:
                why.append("perceived gap closed or inverted")
            elif narrow[i]:
                why.append(f"perceived gap {width[i]:.2f} mm, narrower than the sensor resolves "
                           f"({min_width_mm:.2f} mm): something covers the joint")
            if uncertain[i]:
                why.append(f"2-sigma {checks.coverage * sig_pos[i]:.3g} mm / "
                           f"{checks.coverage * sig_ang[i]:.3g} deg beyond +-{pos_lim:g} mm / +-{ang_lim:g} deg")
            if t_pos[i] or t_w[i]:
                why.append(f"not trusted: 2-sigma {checks.coverage * sig_fit_pos[i]:.3g} mm gap centre / "
                           f"{checks.coverage * sig_w[i]:.3g} mm width beyond {trust_pos:.3g} / "
                           f"{trust_w:.3g} mm")
            if t_unexp[i]:
                why.append(f"not trusted: {int(unexplained[i])} points near the joint off the fitted sections")
            if unseen[i]:
                why.append("not trusted: neither fill-side corner seen (both inferred)")
            if deviates[i]:
                why.append(f"as-built width {width[i]:.2f} mm, offset {dev_mm[i]:.2f} mm, angle {ang[i]:.2f} deg")
        messages[int(i)] = "; ".join(why)
    return flags, doubts, messages
