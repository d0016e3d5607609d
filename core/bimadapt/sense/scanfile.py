"""Scan files: the sensed profiles with their sensor poses (the contract in docs/scan-format.md).

A scan is P profiles of a 2D laser profiler. Profile i holds points (x, z) in the scan plane of
sensor pose i, T_world_sensor; all points sit in one flat (N, 2) array and ``offsets`` (P+1,)
slices it, so a 10-million-point scan loads as three arrays with no per-profile objects. "World"
is the robot's believed site frame (docs/architecture.md).

Formats:
- ``.npz`` (the native format): ``poses``, ``points``, ``offsets``, ``meta`` (JSON string) and the
  optional ``stamps``, ``intensity`` and ``labels`` (labels: a bimadapt extension, the
  ground-truth object index of each point of a simulated scan).
- ``NAME.truth.json`` beside ``NAME.npz``: the ground truth of a simulated scan (a generic dict).
- profile CSV (``profile,x_mm,z_mm``) with a pose sidecar ``NAME.poses.csv``.
- PLY / PCD point clouds in world coordinates (through open3d): export of all world points, and
  import sliced into profiles by the scan planes of a collection plan.

Reading rule for bad points: points with a NaN/inf coordinate are dropped (offsets adjusted) and
counted in ``Scan.dropped_points``; a profile left empty is kept, empty, and counted in
``Scan.empty_profiles``. Everything else that is inconsistent raises ScanFileError naming the file
and the array or profile.

Example::

    from bimadapt.sense.scanfile import read_scan, write_scan
    scan = read_scan("straight.npz")
    for T_world_sensor, profile in scan:        # profile: (n, 2) x, z in mm
        ...
    write_scan(scan, "copy.npz")                # atomic; bit-identical round trip
"""

from __future__ import annotations

import json
import math
import warnings
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..atomic import atomic_path, write_with
from ..errors import ScanFileError
from ..jsonio import json_ready, read_json
from ..tolerance import TOL

FORMAT = "bimadapt-scan"
VERSION = 1
UNITS = "mm"
_REQUIRED = ("poses", "points", "offsets", "meta")
_OPTIONAL = ("stamps", "intensity", "labels")
_CLOUD_SUFFIXES = (".ply", ".pcd")


def sensor_meta(spec) -> dict:
    """The ``meta["sensor"]`` dict of a ProfilerSpec: its fields (mm, degrees, Hz)."""
    from dataclasses import asdict

    return asdict(spec)


def default_meta(sensor: dict | None = None, **extra) -> dict:
    """A meta dict {"format", "version", "units", "sensor", ...extra}."""
    return {"format": FORMAT, "version": VERSION, "units": UNITS, "sensor": dict(sensor or {}), **extra}


def joint_record(model=None, joint_id: str | None = None) -> dict:
    """The meta entries that say what a scan was taken of: {"model": the model's file name (no
    folder), "joint": the joint id}; an unknown one is left out."""
    rec = {}
    if model:
        rec["model"] = Path(str(model)).name
    if joint_id:
        rec["joint"] = str(joint_id)
    return rec


class _Invalid(Exception):
    """A consistency problem; the caller turns it into ValueError or ScanFileError."""


def _rigid_mask(poses: np.ndarray, tol: float = TOL.rigid) -> np.ndarray:
    """(P,) bool: pose i is rigid (same test as bimadapt.frames.is_rigid, vectorised)."""
    R = poses[:, :3, :3]
    ortho = np.abs(np.einsum("pji,pjk->pik", R, R) - np.eye(3)).max(axis=(1, 2)) < tol
    det = np.abs(np.linalg.det(R) - 1.0) < tol
    last = np.abs(poses[:, 3, :] - [0.0, 0.0, 0.0, 1.0]).max(axis=1) < tol
    return ortho & det & last


def _check_arrays(poses, points, offsets, stamps, intensity, labels, allow_nonfinite: bool):
    """Check shapes, dtypes, offsets and poses; raise _Invalid naming the array/profile.

    Returns the arrays converted to their contract dtypes (no copy when already right).
    """
    poses = np.asarray(poses)
    if poses.ndim != 3 or poses.shape[1:] != (4, 4):
        raise _Invalid(f"array 'poses' must be (P, 4, 4), got shape {poses.shape}")
    if not np.issubdtype(poses.dtype, np.floating):
        raise _Invalid(f"array 'poses' must be float, got {poses.dtype}")
    poses = poses.astype(np.float64, copy=False)
    P = poses.shape[0]
    points = np.asarray(points)
    if points.ndim != 2 or points.shape[1] != 2:
        raise _Invalid(f"array 'points' must be (N, 2), got shape {points.shape}")
    if not np.issubdtype(points.dtype, np.floating):
        raise _Invalid(f"array 'points' must be float, got {points.dtype}")
    points = points.astype(np.float64, copy=False)
    N = points.shape[0]
    offsets = np.asarray(offsets)
    if offsets.ndim != 1 or offsets.shape[0] != P + 1:
        raise _Invalid(f"array 'offsets' must be (P+1,) = ({P + 1},) for {P} poses, got shape {offsets.shape}")
    if not np.issubdtype(offsets.dtype, np.integer):
        raise _Invalid(f"array 'offsets' must be integer, got {offsets.dtype}")
    offsets = offsets.astype(np.int64, copy=False)
    if offsets[0] != 0:
        raise _Invalid(f"array 'offsets' must start at 0, starts at {offsets[0]}")
    if offsets[-1] != N:
        raise _Invalid(f"array 'offsets' must end at the number of points {N}, ends at {offsets[-1]}")
    step = np.diff(offsets)
    if P and step.min() < 0:
        i = int(np.argmax(step < 0))
        raise _Invalid(f"array 'offsets' not monotone at profile {i} ({offsets[i]} > {offsets[i + 1]})")
    if not np.all(np.isfinite(poses)):
        i = int(np.argmax(~np.isfinite(poses).all(axis=(1, 2))))
        raise _Invalid(f"array 'poses': profile {i} has a non-finite pose")
    rigid = _rigid_mask(poses)
    if not rigid.all():
        i = int(np.argmax(~rigid))
        raise _Invalid(f"array 'poses': pose of profile {i} is not a rigid transform")
    if not allow_nonfinite and not np.isfinite(points).all():
        k = int(np.argmax(~np.isfinite(points).all(axis=1)))
        i = int(np.searchsorted(offsets, k, side="right") - 1)
        raise _Invalid(f"array 'points': point {k} (profile {i}) is not finite")
    if stamps is not None:
        stamps = np.asarray(stamps)
        if stamps.shape != (P,):
            raise _Invalid(f"array 'stamps' must be (P,) = ({P},), got shape {stamps.shape}")
        if not (np.issubdtype(stamps.dtype, np.floating) or np.issubdtype(stamps.dtype, np.integer)):
            raise _Invalid(f"array 'stamps' must be numeric seconds, got {stamps.dtype}")
        stamps = stamps.astype(np.float64, copy=False)
        if not np.isfinite(stamps).all():
            i = int(np.argmax(~np.isfinite(stamps)))
            raise _Invalid(f"array 'stamps': stamp of profile {i} is not finite")
    if intensity is not None:
        intensity = np.asarray(intensity)
        if intensity.shape != (N,):
            raise _Invalid(f"array 'intensity' must be (N,) = ({N},), got shape {intensity.shape}")
        if not (np.issubdtype(intensity.dtype, np.floating) or np.issubdtype(intensity.dtype, np.integer)):
            raise _Invalid(f"array 'intensity' must be numeric, got {intensity.dtype}")
    if labels is not None:
        labels = np.asarray(labels)
        if labels.shape != (N,):
            raise _Invalid(f"array 'labels' must be (N,) = ({N},), got shape {labels.shape}")
        if not np.issubdtype(labels.dtype, np.integer):
            raise _Invalid(f"array 'labels' must be integer, got {labels.dtype}")
    return poses, points, offsets, stamps, intensity, labels


def _check_meta(meta) -> dict:
    if not isinstance(meta, dict):
        raise _Invalid(f"'meta' must be a JSON object, got {type(meta).__name__}")
    if "format" not in meta:
        raise _Invalid("'meta' has no 'format' (expected 'bimadapt-scan')")
    if meta["format"] != FORMAT:
        raise _Invalid(f"'meta' format is {meta['format']!r}, expected {FORMAT!r}")
    if "version" not in meta:
        raise _Invalid("'meta' has no 'version'")
    if meta["version"] != VERSION:
        raise _Invalid(f"'meta' version {meta['version']!r} is not supported (this reader knows version {VERSION})")
    if meta.get("units", UNITS) != UNITS:
        raise _Invalid(f"'meta' units are {meta['units']!r}, the scan format is in {UNITS!r}")
    if not isinstance(meta.get("sensor", {}), dict):
        raise _Invalid("'meta' sensor must be a JSON object")
    return meta


@dataclass(frozen=True, eq=False)
class Scan:
    """P profiles with their sensor poses.

    poses : (P, 4, 4) float64, mm, T_world_sensor of each profile.
    points : (N, 2) float64, mm, (x, z) in the scan plane; finite.
    offsets : (P+1,) int64, profile i = points[offsets[i]:offsets[i+1]].
    meta : dict, {"format": "bimadapt-scan", "version": 1, "units": "mm", "sensor": {...}, ...};
      missing format/version/units/sensor keys are filled in.
    stamps : (P,) float64 seconds, optional. intensity : (N,) numeric, optional.
    labels : (N,) int, optional; extension: ground-truth object index of each point (simulation).
    dropped_points: non-finite points dropped on reading (0 for a scan built in memory).
    source: the file it was read from, "" otherwise.
    Construction checks everything and raises ValueError naming the array.
    """

    poses: np.ndarray
    points: np.ndarray
    offsets: np.ndarray
    meta: dict = field(default_factory=dict)
    stamps: np.ndarray | None = None
    intensity: np.ndarray | None = None
    labels: np.ndarray | None = None
    dropped_points: int = 0
    source: str = ""

    def __post_init__(self):
        try:
            arrays = _check_arrays(
                self.poses, self.points, self.offsets, self.stamps, self.intensity, self.labels, False
            )
            meta = _check_meta({**default_meta(), **dict(self.meta)})
        except _Invalid as e:
            raise ValueError(str(e)) from None
        for name, value in zip(("poses", "points", "offsets", "stamps", "intensity", "labels"), arrays):
            object.__setattr__(self, name, value)
        object.__setattr__(self, "meta", meta)

    @classmethod
    def from_profiles(cls, poses, profiles, meta=None, stamps=None, intensity=None, labels=None) -> "Scan":
        """Build a Scan from a list of P profiles, each (n_i, 2) float mm (x, z).

        intensity, labels: optional lists of P arrays (n_i,) matching the profiles.
        """
        poses = np.asarray(poses, dtype=np.float64)
        profiles = [np.asarray(p, dtype=np.float64).reshape(-1, 2) for p in profiles]
        if poses.ndim != 3 or len(profiles) != poses.shape[0]:
            raise ValueError(f"profiles: got {len(profiles)} profiles for poses of shape {poses.shape}")
        counts = np.array([len(p) for p in profiles], dtype=np.int64)
        offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        points = np.concatenate(profiles) if profiles else np.zeros((0, 2))

        def flat(per_profile):
            if per_profile is None:
                return None
            return np.concatenate([np.asarray(x).reshape(-1) for x in per_profile]) if profiles else np.zeros(0)

        return cls(poses, points, offsets, dict(meta or {}), stamps, flat(intensity), flat(labels))

    @property
    def n_profiles(self) -> int:
        return int(self.poses.shape[0])

    @property
    def n_points(self) -> int:
        return int(self.points.shape[0])

    @property
    def counts(self) -> np.ndarray:
        """(P,) int64 number of points of each profile."""
        return np.diff(self.offsets)

    @property
    def empty_profiles(self) -> int:
        """How many profiles hold no point (kept as empty, never removed)."""
        return int(np.count_nonzero(self.counts == 0))

    def __len__(self) -> int:
        return self.n_profiles

    def _index(self, i) -> int:
        i = int(i)
        if not -self.n_profiles <= i < self.n_profiles:
            raise IndexError(f"profile {i} out of range for a scan of {self.n_profiles} profiles")
        return i % self.n_profiles

    def profile(self, i: int) -> np.ndarray:
        """(n, 2) float64, mm: the points (x, z) of profile ``i`` (a view)."""
        i = self._index(i)
        return self.points[self.offsets[i] : self.offsets[i + 1]]

    def world_points(self, i: int) -> np.ndarray:
        """(n, 3) float64, mm: profile ``i`` in world, T_world_sensor @ [x, 0, z, 1]."""
        i = self._index(i)
        p, T = self.profile(i), self.poses[i]
        return p[:, :1] * T[:3, 0] + p[:, 1:2] * T[:3, 2] + T[:3, 3]

    def profile_index(self) -> np.ndarray:
        """(N,) int64: the profile of every point."""
        return np.repeat(np.arange(self.n_profiles, dtype=np.int64), self.counts)

    def all_world_points(self) -> np.ndarray:
        """(N, 3) float64, mm: every point in world."""
        T = self.poses[self.profile_index()]
        return self.points[:, :1] * T[:, :3, 0] + self.points[:, 1:2] * T[:, :3, 2] + T[:, :3, 3]

    def __iter__(self):
        """Yields (T_world_sensor (4, 4), profile (n, 2)) for each profile in order."""
        for i in range(self.n_profiles):
            yield self.poses[i], self.points[self.offsets[i] : self.offsets[i + 1]]


# ---------------------------------------------------------------------------------------------
# atomic output


def _check_out_dir(path: Path) -> Path:
    path = Path(path)
    if not path.parent.is_dir():
        from ..errors import OutputError

        raise OutputError(f"{path}: folder {path.parent} does not exist")
    return path


# ---------------------------------------------------------------------------------------------
# .npz


def write_scan(scan: Scan, path) -> Path:
    """Write ``scan`` to ``path`` (.npz, uncompressed, no pickles), atomically. Returns the path."""
    if not isinstance(scan, Scan):
        raise ValueError(f"scan: expected a Scan, got {type(scan).__name__}")
    path = _check_out_dir(Path(path))
    try:
        meta = json.dumps(json_ready(scan.meta), allow_nan=False)
    except (TypeError, ValueError) as e:
        raise ValueError(f"scan.meta: not JSON-serialisable ({e})") from None
    arrays = {"poses": scan.poses, "points": scan.points, "offsets": scan.offsets, "meta": np.array(meta)}
    for name in _OPTIONAL:
        if getattr(scan, name) is not None:
            arrays[name] = getattr(scan, name)
    write_with(path, lambda f: np.savez(f, **arrays))
    return path


def _finite_rows(points: np.ndarray, offsets: np.ndarray):
    """Drop non-finite points: returns (keep mask or None, new offsets, number dropped)."""
    finite = np.isfinite(points).all(axis=1)
    dropped = int(points.shape[0] - np.count_nonzero(finite))
    if dropped == 0:
        return None, offsets, 0
    kept_before = np.concatenate([[0], np.cumsum(finite, dtype=np.int64)])
    return finite, kept_before[offsets], dropped


MAX_COORDINATE_MM = 1e9
"""Largest coordinate (mm) of a scan's points and sensor positions: beyond, arithmetic loses every
millimetre (and a scan of 1000 km has no use)."""


def _assemble(where: str, poses, points, offsets, meta, stamps=None, intensity=None, labels=None) -> Scan:
    """Validate arrays read from ``where``, apply the NaN rule, and build the Scan."""
    try:
        meta = _check_meta(meta)
        poses, points, offsets, stamps, intensity, labels = _check_arrays(
            poses, points, offsets, stamps, intensity, labels, True
        )
    except _Invalid as e:
        raise ScanFileError(f"{where}: {e}") from None
    for name, a in (("poses", poses[:, :3, 3]), ("points", points)):
        with np.errstate(invalid="ignore"):
            big = np.isfinite(a) & (np.abs(a) > MAX_COORDINATE_MM)
        if big.any():
            raise ScanFileError(f"{where}: array '{name}' holds a coordinate of {a[big][0]:g} mm, beyond "
                                f"+-{MAX_COORDINATE_MM:g} mm")
    keep, offsets, dropped = _finite_rows(points, offsets)
    if keep is not None:
        points = points[keep]
        intensity = None if intensity is None else intensity[keep]
        labels = None if labels is None else labels[keep]
    return Scan(poses, points, offsets, meta, stamps, intensity, labels, dropped_points=dropped, source=where)


def _npy_header(fh, member: str, where: str):
    """(shape, dtype, header bytes) of the .npy member open as ``fh``, from its header alone."""
    fmt = np.lib.format
    try:
        version = fmt.read_magic(fh)
        if version == (1, 0):
            shape, _, dtype = fmt.read_array_header_1_0(fh)
        elif version == (2, 0):
            shape, _, dtype = fmt.read_array_header_2_0(fh)
        else:
            raise ValueError(f"unsupported .npy format version {version[0]}.{version[1]}")
    except ValueError as e:
        raise ScanFileError(f"{where}: member '{member}' has no readable .npy header ({e})") from None
    return shape, dtype, fh.tell()


def _check_members(path: Path, where: str) -> None:
    """Check the arrays of a .npz scan from their .npy headers, before any is read: uncompressed
    members only (the format is ``np.savez``'s), no object arrays, each array's declared bytes
    within the member, and the profiles, points and total bytes within bimadapt.limits."""
    from ..limits import LIMITS, check_count

    size = path.stat().st_size
    total = 0
    with zipfile.ZipFile(path) as zf:
        infos = {i.filename: i for i in zf.infolist()}
        for name in _REQUIRED + _OPTIONAL:
            info = infos.get(f"{name}.npy")
            if info is None:
                continue
            member = info.filename
            if info.compress_type != zipfile.ZIP_STORED:
                raise ScanFileError(f"{where}: member '{member}' is compressed; scan files are uncompressed "
                                    "(np.savez, not np.savez_compressed)")
            if info.file_size > size:
                raise ScanFileError(f"{where}: member '{member}' declares {info.file_size:,} bytes, more than the file holds")
            with zf.open(info) as fh:
                shape, dtype, offset = _npy_header(fh, member, where)
            if dtype.hasobject:
                raise ScanFileError(f"{where}: holds a pickled object array; scan files hold plain arrays only")
            nbytes = math.prod(shape) * dtype.itemsize
            if nbytes > info.file_size - offset:
                raise ScanFileError(f"{where}: array '{name}' declares shape {shape} of {dtype} ({nbytes:,} bytes), "
                                    f"more than its member holds ({max(info.file_size - offset, 0):,} bytes)")
            total += nbytes
            check_count(total, LIMITS.scan_bytes, f"{where}: the bytes of its arrays", error=ScanFileError)
            if name == "poses" and shape:
                check_count(shape[0], LIMITS.profiles, f"{where}: array 'poses': the profiles", error=ScanFileError)
            if name == "points" and shape:
                check_count(shape[0], LIMITS.points, f"{where}: array 'points': the points", error=ScanFileError)


def read_scan(path) -> Scan:
    """Read a .npz scan; validates everything (see the module docstring for the NaN rule).

    Raises ScanFileError (one line, naming the file and the array/profile) on a missing or
    broken file, wrong format/version, inconsistent arrays or a non-rigid pose.
    """
    path = Path(path)
    where = str(path)
    if not path.is_file():
        raise ScanFileError(f"{where}: no such scan file")
    with open(path, "rb") as fh:
        if fh.read(4) != b"PK\x03\x04":  # np.load takes anything else for a pickle
            raise ScanFileError(f"{where}: not an .npz scan (not a zip archive)")
    try:
        _check_members(path, where)
        with np.load(path, allow_pickle=False) as z:
            names = set(z.files)
            missing = [n for n in _REQUIRED if n not in names]
            if missing:
                raise ScanFileError(f"{where}: missing array '{missing[0]}' (a scan needs {', '.join(_REQUIRED)})")
            arrays = {n: z[n] for n in _REQUIRED + _OPTIONAL if n in names}
    except ScanFileError:
        raise
    except ValueError as e:
        if "pickle" in str(e):
            raise ScanFileError(f"{where}: holds a pickled object array; scan files hold plain arrays only") from None
        raise ScanFileError(f"{where}: not a readable .npz scan ({e})") from None
    except (OSError, zipfile.BadZipFile, EOFError) as e:
        raise ScanFileError(f"{where}: not a readable .npz scan ({e})") from None
    raw = arrays.pop("meta")
    if raw.shape != () or raw.dtype.kind not in "US":
        raise ScanFileError(f"{where}: array 'meta' must be a JSON string, got {raw.dtype} of shape {raw.shape}")
    text = raw.item()
    if isinstance(text, bytes):
        text = text.decode("utf-8", errors="replace")
    try:
        meta = json.loads(text)
    except json.JSONDecodeError as e:
        raise ScanFileError(f"{where}: array 'meta' is not valid JSON ({e})") from None
    return _assemble(where, meta=meta, **arrays)


# ---------------------------------------------------------------------------------------------
# truth sidecar


def truth_path(scan_path) -> Path:
    """NAME.truth.json beside NAME.npz (also accepts the .truth.json path itself)."""
    p = Path(scan_path)
    if p.name.endswith(".truth.json"):
        return p
    return p.with_name(p.stem + ".truth.json") if p.suffix == ".npz" else p.with_name(p.name + ".truth.json")


def write_truth(truth: dict, scan_path) -> Path:
    """Write the ground truth dict of a simulated scan to NAME.truth.json, atomically.

    Arrays become (nested) lists; NaN/inf become null. Returns the sidecar path.
    """
    if not isinstance(truth, dict):
        raise ValueError(f"truth: expected a dict, got {type(truth).__name__}")
    path = _check_out_dir(truth_path(scan_path))
    try:
        text = json.dumps(json_ready(truth), indent=1, sort_keys=True, allow_nan=False)
    except (TypeError, ValueError) as e:
        raise ValueError(f"truth: not JSON-serialisable ({e})") from None
    write_with(path, lambda f: f.write(text.encode("utf-8")))
    return path


def read_truth(scan_path) -> dict:
    """The ground truth dict beside a scan; ScanFileError when missing or not a JSON object."""
    path = truth_path(scan_path)
    scan = str(scan_path).replace("{", "{{").replace("}", "}}")
    return read_json(path, ScanFileError, missing=f"{{path}}: no truth sidecar for scan {scan}",
                     not_object="{path}: the truth sidecar must hold a JSON object")


# ---------------------------------------------------------------------------------------------
# profile CSV


CSV_HEADER = "profile,x_mm,z_mm"
POSES_HEADER = "profile," + ",".join(f"t{r}{c}" for r in range(4) for c in range(4))


def poses_csv_path(csv_path) -> Path:
    """NAME.poses.csv beside NAME.csv."""
    p = Path(csv_path)
    return p.with_name((p.stem if p.suffix == ".csv" else p.name) + ".poses.csv")


def write_profiles_csv(scan: Scan, path) -> tuple[Path, Path]:
    """Write ``scan`` as a profile CSV and its pose sidecar, each atomically.

    NAME.csv: header ``profile,x_mm,z_mm[,intensity]``, one row per point.
    NAME.poses.csv: header ``profile,t00,...,t33[,stamp_s]``, one row per profile (row-major pose).
    Numbers are written with 17 significant digits, so a round trip is exact. Meta and labels
    are not kept (use .npz for a complete scan).
    """
    if not isinstance(scan, Scan):
        raise ValueError(f"scan: expected a Scan, got {type(scan).__name__}")
    path = _check_out_dir(Path(path))
    ppath = poses_csv_path(path)
    idx = scan.profile_index()
    cols = [idx.astype(np.float64), scan.points[:, 0], scan.points[:, 1]]
    header = CSV_HEADER
    fmt = ["%d", "%.17g", "%.17g"]
    if scan.intensity is not None:
        cols.append(scan.intensity.astype(np.float64))
        header += ",intensity"
        fmt.append("%.17g")
    table = np.column_stack(cols) if scan.n_points else np.zeros((0, len(cols)))
    pose_cols = [np.arange(scan.n_profiles, dtype=np.float64), scan.poses.reshape(-1, 16)]
    pheader, pfmt = POSES_HEADER, ["%d"] + ["%.17g"] * 16
    if scan.stamps is not None:
        pose_cols.append(scan.stamps)
        pheader += ",stamp_s"
        pfmt.append("%.17g")
    ptable = np.column_stack(pose_cols)

    def save(t, h, fm):
        return lambda f: np.savetxt(f, t, fmt=fm, delimiter=",", header=h, comments="")

    write_with(path, save(table, header, fmt))
    write_with(ppath, save(ptable, pheader, pfmt))
    return path, ppath


def _read_csv_table(path: Path, expected: list[str], optional: list[str]):
    """(header names, (rows, cols) float64 table) of a numeric CSV; ScanFileError on problems."""
    if not path.is_file():
        raise ScanFileError(f"{path}: no such file")
    with open(path, encoding="utf-8", errors="replace") as f:
        head = f.readline().strip()
    names = [h.strip() for h in head.split(",")]
    n = len(expected)
    if names[:n] != expected or any(h not in optional for h in names[n:]) or len(set(names)) != len(names):
        raise ScanFileError(f"{path}: header must be '{','.join(expected)}' (optional: {','.join(optional)}), got '{head}'")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # "input contained no data": a scan of empty profiles
            table = np.loadtxt(path, delimiter=",", skiprows=1, dtype=np.float64, ndmin=2)
    except ValueError as e:
        raise ScanFileError(f"{path}: unreadable row ({str(e).splitlines()[0]})") from None
    if table.size == 0:
        table = np.zeros((0, len(names)))
    if table.shape[1] != len(names):
        raise ScanFileError(f"{path}: rows have {table.shape[1]} columns, header has {len(names)}")
    return names, table


def _integral_column(path: Path, col: np.ndarray, what: str) -> np.ndarray:
    bad = ~np.isfinite(col) | (col != np.round(col))
    if bad.any():
        row = int(np.argmax(bad))
        raise ScanFileError(f"{path}: line {row + 2}: {what} {col[row]!r} is not an integer")
    return col.astype(np.int64)


def read_profiles_csv(path, sensor: dict | None = None) -> Scan:
    """Read a profile CSV and its NAME.poses.csv sidecar (see write_profiles_csv).

    Profiles without rows are empty profiles; rows need not be sorted (a stable sort by profile
    keeps each profile's point order). The NaN rule of read_scan applies. sensor: meta["sensor"].
    """
    path = Path(path)
    ppath = poses_csv_path(path)
    names, table = _read_csv_table(path, CSV_HEADER.split(","), ["intensity"])
    pnames, ptable = _read_csv_table(ppath, POSES_HEADER.split(","), ["stamp_s"])
    P = ptable.shape[0]
    pidx = _integral_column(ppath, ptable[:, 0], "profile")
    if not np.array_equal(pidx, np.arange(P)):
        row = int(np.argmax(pidx != np.arange(P)))
        raise ScanFileError(f"{ppath}: line {row + 2}: profile {pidx[row]}, expected {row} (one row per profile, in order)")
    poses = ptable[:, 1:17].reshape(P, 4, 4)
    stamps = ptable[:, 17].copy() if "stamp_s" in pnames else None
    idx = _integral_column(path, table[:, 0], "profile")
    out = (idx < 0) | (idx >= P)
    if out.any():
        row = int(np.argmax(out))
        raise ScanFileError(f"{path}: line {row + 2}: profile {idx[row]} has no pose in {ppath.name} ({P} poses)")
    order = np.argsort(idx, kind="stable")
    points = np.ascontiguousarray(table[order, 1:3])
    intensity = table[order, 3].copy() if "intensity" in names else None
    offsets = np.concatenate([[0], np.cumsum(np.bincount(idx, minlength=P))]).astype(np.int64)
    meta = default_meta(sensor, imported_from=str(path))
    return _assemble(str(path), poses, points, offsets, meta, stamps, intensity)


def read_any_scan(path, sensor: dict | None = None) -> Scan:
    """A .npz scan (read_scan) or a profile CSV pair (read_profiles_csv), by the suffix.

    sensor : meta["sensor"] of a CSV scan (a CSV pair records none); ignored for .npz.
    """
    return read_profiles_csv(path, sensor=sensor) if str(path).lower().endswith(".csv") else read_scan(path)


# ---------------------------------------------------------------------------------------------
# point clouds (PLY / PCD) and slicing by scan planes


@dataclass(frozen=True)
class SliceOptions:
    """How a world point cloud is cut into profiles.

    slab_mm: thickness of the slab around each scan plane (points within +-slab_mm/2 of it);
      None = the collection plan's step, so parallel planes share out the cloud without gaps.
    field_of_view: also drop points outside the profiler's field of view (ProfilerSpec.in_view).
    """

    slab_mm: float | None = None
    field_of_view: bool = False


def _slab_profile(points_world, T, half, candidates=None):
    """Indices (ascending) of points within +-half of T's x-z plane, and their (x, z)."""
    P = points_world if candidates is None else points_world[candidates]
    d = P - T[:3, 3]
    y = d @ T[:3, 1]
    sel = np.flatnonzero(np.abs(y) <= half)
    d = d[sel]
    xz = np.column_stack([d @ T[:3, 0], d @ T[:3, 2]])
    idx = sel if candidates is None else candidates[sel]
    return idx, xz


def _finish(parts, fov_spec):
    """Sort each profile by x, apply the field of view, stack into (points, offsets, index)."""
    pts, src, counts = [], [], []
    for idx, xz in parts:
        if fov_spec is not None:
            m = fov_spec.in_view(xz[:, 0], xz[:, 1])
            idx, xz = idx[m], xz[m]
        o = np.argsort(xz[:, 0], kind="stable")
        pts.append(xz[o])
        src.append(idx[o])
        counts.append(len(o))
    offsets = np.concatenate([[0], np.cumsum(counts, dtype=np.int64)]).astype(np.int64)
    points = np.concatenate(pts) if pts else np.zeros((0, 2))
    source = np.concatenate(src).astype(np.int64) if src else np.zeros(0, np.int64)
    return points.reshape(-1, 2), offsets, source


def slice_naive(points_world, poses, slab_mm: float, fov_spec=None):
    """Reference slicing: every plane tested against every point (O(P N)).

    Same inputs and outputs as slice_points.
    """
    half = 0.5 * float(slab_mm)
    return _finish([_slab_profile(points_world, T, half) for T in poses], fov_spec)


def slice_points(points_world, poses, slab_mm: float, fov_spec=None):
    """Cut a world point cloud into profiles by the scan planes (sensor x-z planes) of ``poses``.

    points_world : (M, 3) float, mm, world. poses : (P, 4, 4) float, T_world_sensor.
    slab_mm: points with |y_sensor| <= slab_mm / 2 belong to a profile, projected to (x, z).
    fov_spec: optional ProfilerSpec; points outside its field of view are dropped.
    Returns (points (N, 2) float64 mm, offsets (P+1,) int64, source (N,) int64 index into
    points_world); each profile sorted by x. Non-finite points are ignored. A point may fall in several overlapping slabs.

    When all plane normals are parallel (a straight plan), candidates are found by sorting along
    the common normal; the exact per-plane test is then the same as in slice_naive, so both
    return identical results (tested).
    """
    pw = np.asarray(points_world, dtype=np.float64)
    if pw.ndim != 2 or pw.shape[1] != 3:
        raise ValueError(f"points_world: expected (M, 3), got shape {pw.shape}")
    poses = np.asarray(poses, dtype=np.float64)
    if poses.ndim != 3 or poses.shape[1:] != (4, 4):
        raise ValueError(f"poses: expected (P, 4, 4), got shape {poses.shape}")
    if not (math.isfinite(slab_mm) and slab_mm > 0):
        raise ValueError(f"slab_mm: must be > 0, got {slab_mm}")
    finite = np.isfinite(pw).all(axis=1)
    if not finite.all():  # slice the finite points, report indices into the caller's array
        kept = np.flatnonzero(finite)
        points, offsets, source = slice_points(pw[kept], poses, slab_mm, fov_spec)
        return points, offsets, kept[source]
    half = 0.5 * float(slab_mm)
    if len(poses) == 0 or len(pw) == 0:
        return _finish([(np.zeros(0, np.int64), np.zeros((0, 2))) for _ in poses], fov_spec)
    normals = poses[:, :3, 1]
    n0 = normals[0]
    dev = float(np.linalg.norm(normals - n0, axis=1).max())
    if dev > math.radians(TOL.angle_deg):
        return slice_naive(pw, poses, slab_mm, fov_spec)
    # parallel planes: |n_i.(p - o_i) - (n0.p - n0.o_i)| <= dev * |p - o_i|; widen by that.
    u = pw @ n0
    order = np.argsort(u, kind="stable")
    us = u[order]
    c = poses[:, :3, 3] @ n0
    reach = float(np.linalg.norm(pw, axis=1).max() + np.linalg.norm(poses[:, :3, 3], axis=1).max())
    margin = dev * reach + TOL.length_mm
    lo = np.searchsorted(us, c - half - margin, side="left")
    hi = np.searchsorted(us, c + half + margin, side="right")
    parts = []
    for i, T in enumerate(poses):
        cand = np.sort(order[lo[i] : hi[i]])
        parts.append(_slab_profile(pw, T, half, cand))
    return _finish(parts, fov_spec)


def read_point_cloud(path, plan, options: SliceOptions = SliceOptions(), model=None) -> Scan:
    """Import a PLY/PCD point cloud in world coordinates as a Scan, sliced by ``plan``'s planes.

    Read with open3d's tensor reader (``o3d.t.io.read_point_cloud``): it keeps float64
    coordinates; the legacy ``o3d.io.read_point_cloud`` of open3d 0.20 misreads float64 PCD files.

    plan: a bimadapt.sense.plan.CollectionPlan; its recorded ``poses`` become the scan's poses.
    model: the model file the plan's joint comes from; ``meta`` records its name and the joint id.
    Non-finite points are dropped and counted. Raises ScanFileError for a missing, unreadable or
    empty cloud.
    """
    import open3d as o3d

    path = Path(path)
    where = str(path)
    if path.suffix.lower() not in _CLOUD_SUFFIXES:
        raise ScanFileError(f"{where}: point clouds must be .ply or .pcd")
    if not path.is_file():
        raise ScanFileError(f"{where}: no such point cloud file")
    from .plan import CollectionPlan

    if not isinstance(plan, CollectionPlan):
        raise ValueError(f"plan: expected a CollectionPlan, got {type(plan).__name__}")
    cloud = o3d.t.io.read_point_cloud(where)
    pw = cloud.point.positions.numpy().astype(np.float64) if "positions" in cloud.point else np.zeros((0, 3))
    if pw.shape[0] == 0:
        raise ScanFileError(f"{where}: holds no points (empty or unreadable {path.suffix} file)")
    finite = np.isfinite(pw).all(axis=1)
    dropped = int(pw.shape[0] - np.count_nonzero(finite))
    slab = options.slab_mm if options.slab_mm is not None else plan.step_mm
    fov = plan.spec if options.field_of_view else None
    points, offsets, _ = slice_points(pw[finite], plan.poses, slab, fov)
    meta = default_meta(sensor_meta(plan.spec), imported_from=where, **joint_record(model, plan.joint_id),
                        slab_mm=float(slab))
    return Scan(np.array(plan.poses), points, offsets, meta, dropped_points=dropped, source=where)


def write_point_cloud(scan: Scan, path) -> Path:
    """Export every point of ``scan`` in world coordinates to PLY or PCD (binary float64), atomically.

    Intensity, when present, is written as grey colours scaled to its range.
    """
    import open3d as o3d

    if not isinstance(scan, Scan):
        raise ValueError(f"scan: expected a Scan, got {type(scan).__name__}")
    path = _check_out_dir(Path(path))
    if path.suffix.lower() not in _CLOUD_SUFFIXES:
        raise ValueError(f"path: point clouds are written as .ply or .pcd, not {path.suffix!r}")
    cloud = o3d.t.geometry.PointCloud(o3d.core.Tensor(scan.all_world_points().reshape(-1, 3)))
    if scan.intensity is not None and scan.n_points:
        v = scan.intensity.astype(np.float64)
        span = float(v.max() - v.min())
        g = (v - v.min()) / span if span > 0 else np.zeros_like(v)
        cloud.point.colors = o3d.core.Tensor(np.repeat(g[:, None], 3, axis=1).astype(np.float32))

    def write(name):
        if not o3d.t.io.write_point_cloud(name, cloud, write_ascii=False):
            from ..errors import OutputError

            raise OutputError(f"{path}: open3d could not write the point cloud")

    with atomic_path(path) as tmp:
        write(str(tmp))
    return path
