"""The dispenser robot's model: a KUKA six-axis arm with a spherical wrist, read from its URDF.

It describes hardware, so the cell file (model/cell.py) can check a HOME pose against the axis
ranges without importing the reach check (execute/kinematics.py, which also documents KUKA's
Status and Turn). Forward kinematics and the Jacobian come from pinocchio, the inverse kinematics
is closed form and checked against it.

Example::

    from bimadapt.hardware.robot import load_robot
    robot = load_robot("kuka_kr120_r2700_2")
    T = robot.fk([0, -90, 90, 0, 0, 0])        # (4, 4) T_robroot_flange, mm
"""

from __future__ import annotations

import functools
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

ROBOTS = {"kuka_kr120_r2700_2": "kuka_kr120_r2700_2.urdf"}
"""Packaged robot models (name -> file in bimadapt/data/robots)."""
AXES = ("A1", "A2", "A3", "A4", "A5", "A6")
_KUKA_AXES = ((0, 0, -1), (0, 1, 0), (0, 1, 0), (-1, 0, 0), (0, 1, 0), (-1, 0, 0))


@dataclass(frozen=True, eq=False)
class RobotModel:
    """A KUKA six-axis arm with a spherical wrist, from its URDF.

    lower_deg, upper_deg, speed_deg_s: (6,) axis ranges and rated speeds. a1, d1, a2, b, d4, d6: mm,
    the shoulder's offset ahead of and above the foot, the upper arm, the forearm axis's offset
    above A3, the wrist centre ahead of A3, the flange beyond the wrist centre.
    """

    name: str
    urdf: Path
    lower_deg: np.ndarray
    upper_deg: np.ndarray
    speed_deg_s: np.ndarray
    a1: float
    d1: float
    a2: float
    b: float
    d4: float
    d6: float

    @functools.cached_property
    def _pin(self) -> tuple:
        """(pinocchio model, data, flange frame id), built on first use (importing pinocchio takes
        a moment; loading a cell file only needs the URDF's figures)."""
        import pinocchio as pin

        model = pin.buildModelFromUrdf(str(self.urdf))
        fid = model.getFrameId("flange") if model.existFrame("flange") else model.nframes - 1
        return model, model.createData(), fid

    @property
    def phi_deg(self) -> float:
        """A3 angle at which upper arm and wrist centre are in line (Status bit 1 threshold)."""
        return math.degrees(math.atan2(self.b, self.d4))

    def fk(self, q_deg) -> np.ndarray:
        """(4, 4) T_robroot_flange, mm, of axis values q_deg (6,) (pinocchio)."""
        import pinocchio as pin

        model, data, fid = self._pin
        pin.framesForwardKinematics(model, data, np.radians(np.asarray(q_deg, dtype=np.float64)))
        M = data.oMf[fid]
        T = np.eye(4)
        T[:3, :3] = M.rotation
        T[:3, 3] = M.translation * 1000.0
        return T

    def jacobian(self, q_deg) -> np.ndarray:
        """(6, 6) flange Jacobian in the robot's foot axes (linear m/rad over angular rad/rad)."""
        import pinocchio as pin

        model, data, fid = self._pin
        q = np.radians(np.asarray(q_deg, dtype=np.float64))
        return pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)

    def ik(self, T_robroot_flange) -> np.ndarray:
        """All closed-form solutions of (N, 4, 4) flange poses (mm): (N, 8, 6) axis values in deg,
        NaN where a solution does not exist. Solution k has Status bits: overhead = k & 1,
        elbow-down (bit 1 = 0) = (k >> 1) & 1, wrist flip = (k >> 2) & 1 (before A5's sign is known);
        A4 and A6 in (-180, 180]."""
        T = np.asarray(T_robroot_flange, dtype=np.float64).reshape(-1, 4, 4)
        n = len(T)
        R = T[:, :3, :3]
        w = T[:, :3, 3] - self.d6 * R[:, :, 0]  # wrist centre: flange x is out of the flange
        out = np.full((n, 8, 6), np.nan)
        rho = np.hypot(w[:, 0], w[:, 1])
        L = math.hypot(self.d4, self.b)
        psi = math.atan2(self.b, self.d4)
        for over in (0, 1):
            th1 = -np.arctan2(w[:, 1], w[:, 0]) + (math.pi if over else 0.0)
            th1 = (th1 + math.pi) % (2 * math.pi) - math.pi
            r = (-rho if over else rho) - self.a1
            h = w[:, 2] - self.d1
            c = (r * r + h * h - self.a2 ** 2 - L ** 2) / (2 * self.a2 * L)
            for down in (0, 1):
                gamma = np.arccos(np.clip(c, -1.0, 1.0)) * (1.0 if down else -1.0)  # beta - alpha
                alpha = np.arctan2(h, r) - np.arctan2(L * np.sin(gamma), self.a2 + L * np.cos(gamma))
                th2 = -alpha
                th3 = -(alpha + gamma) + psi + alpha
                bad = np.abs(c) > 1.0
                # wrist: R = Rz(-th1) Ry(th2 + th3) Rx(-a4) Ry(a5) Rx(-a6)
                R03 = _rz(-th1) @ _ry(th2 + th3)
                M = np.einsum("nji,njk->nik", R03, R)
                v = np.arccos(np.clip(M[:, 0, 0], -1.0, 1.0))
                for flip in (0, 1):
                    if flip == 0:
                        u = np.arctan2(M[:, 1, 0], -M[:, 2, 0])
                        ww = np.arctan2(M[:, 0, 1], M[:, 0, 2])
                        vv = v
                    else:
                        u = np.arctan2(-M[:, 1, 0], M[:, 2, 0])
                        ww = np.arctan2(-M[:, 0, 1], -M[:, 0, 2])
                        vv = -v
                    q = np.stack([th1, th2, th3, -u, vv, -ww], axis=1)
                    q[bad] = np.nan
                    out[:, over | (down << 1) | (flip << 2)] = np.degrees(q)
        return out

    def wrist_centre(self, T_robroot_flange) -> np.ndarray:
        """(N, 3) mm: the wrist centre of flange poses (N, 4, 4)."""
        T = np.asarray(T_robroot_flange, dtype=np.float64).reshape(-1, 4, 4)
        return T[:, :3, 3] - self.d6 * T[:, :3, 0]


def _rz(t):
    c, s = np.cos(t), np.sin(t)
    z, o = np.zeros_like(t), np.ones_like(t)
    return np.stack([np.stack([c, -s, z], -1), np.stack([s, c, z], -1), np.stack([z, z, o], -1)], -2)


def _ry(t):
    c, s = np.cos(t), np.sin(t)
    z, o = np.zeros_like(t), np.ones_like(t)
    return np.stack([np.stack([c, z, s], -1), np.stack([z, o, z], -1), np.stack([-s, z, c], -1)], -2)


def robot_path(name: str) -> Path:
    """The URDF of a packaged robot model, or ValueError naming the known ones."""
    if name not in ROBOTS:
        raise ValueError(f"unknown robot model '{name}' (known: {', '.join(sorted(ROBOTS))})")
    return Path(str(resources.files("bimadapt") / "data" / "robots" / ROBOTS[name]))


@functools.lru_cache(maxsize=8)
def load_robot(name_or_path: str) -> RobotModel:
    """A RobotModel from a packaged name (ROBOTS) or a URDF path. ValueError when the URDF is not a
    KUKA six-axis arm with a spherical wrist in KUKA's axis conventions (see the packaged URDF)."""
    path = robot_path(name_or_path) if name_or_path in ROBOTS else Path(name_or_path)
    if not path.is_file():
        raise ValueError(f"{path}: robot model not found")
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as e:
        raise ValueError(f"{path}: not a URDF ({e})") from None
    joints = [j for j in root.findall("joint") if j.get("type") == "revolute"]
    if len(joints) != 6:
        raise ValueError(f"{path}: expected 6 revolute joints, found {len(joints)}")
    org, lo, hi, vel = [], [], [], []
    for j, want in zip(joints, _KUKA_AXES):
        axis = tuple(float(x) for x in (j.find("axis").get("xyz")).split())
        if not np.allclose(axis, want):
            raise ValueError(f"{path}: joint {j.get('name')}: axis {axis}, expected KUKA's {want}")
        o = j.find("origin")
        if o is not None and o.get("rpy") and not np.allclose([float(x) for x in o.get("rpy").split()], 0):
            raise ValueError(f"{path}: joint {j.get('name')}: link frames must stay parallel (rpy 0)")
        org.append([float(x) * 1000.0 for x in (o.get("xyz") if o is not None else "0 0 0").split()])
        lim = j.find("limit")
        lo.append(math.degrees(float(lim.get("lower"))))
        hi.append(math.degrees(float(lim.get("upper"))))
        vel.append(math.degrees(float(lim.get("velocity"))))
    org = np.array(org)
    # the structure the closed form assumes: A2 on the x axis ahead of A1, A3 along x, A4 above A3,
    # A5 along x, A6 along x (the flange beyond)
    bad = [org[0, :2], org[1, 1:], org[2, 1:], org[3, :2], org[4, 1:], org[5, 1:]]
    if any(np.abs(b).max() > 1e-6 for b in bad):
        raise ValueError(f"{path}: not a KUKA arm with a spherical wrist (offsets off the arm's plane)")
    return RobotModel(
        name=root.get("name") or path.stem, urdf=path, lower_deg=np.array(lo), upper_deg=np.array(hi),
        speed_deg_s=np.array(vel), a1=org[1, 0], d1=org[0, 2] + org[1, 2], a2=org[2, 0],
        b=org[3, 2], d4=org[3, 0] + org[4, 0], d6=org[5, 0],
    )


def status_turn(robot: RobotModel, q_deg) -> tuple[int, int]:
    """KUKA Status and Turn of axis values q_deg (6,) (see the module docstring)."""
    q = np.asarray(q_deg, dtype=np.float64)
    w = robot.wrist_centre(robot.fk(q))[0]
    t1 = math.radians(q[0])
    x1 = w[0] * math.cos(t1) - w[1] * math.sin(t1)
    s = (1 if x1 < 0 else 0) | ((1 if q[2] >= robot.phi_deg else 0) << 1) | ((1 if q[4] <= 0 else 0) << 2)
    t = sum(1 << i for i in range(6) if q[i] < 0)
    return s, t
