"""Scan files: .npz contract, NaN rule, truth sidecar, profile CSV, PLY/PCD, slicing by planes."""

from __future__ import annotations

import json
import zipfile

import numpy as np
import pytest

from helpers_poses import random_pose, random_poses

from bimadapt.errors import ScanFileError
from bimadapt.frames import transform_points
from bimadapt.sense.plan import CollectionPlan
from bimadapt.sense.profiler import GOCATOR_2350
from bimadapt.sense.scanfile import (
    Scan,
    SliceOptions,
    read_point_cloud,
    read_profiles_csv,
    read_scan,
    read_truth,
    sensor_meta,
    slice_naive,
    slice_points,
    truth_path,
    write_point_cloud,
    write_profiles_csv,
    write_scan,
    write_truth,
)


def make_scan(rng, P=12, empty=(3,), with_optional=True):
    poses = random_poses(rng, P, 500.0)
    profiles = []
    for i in range(P):
        n = 0 if i in empty else int(rng.integers(5, 40))
        x = np.sort(rng.uniform(-80, 80, n))
        profiles.append(np.column_stack([x, rng.uniform(300, 700, n)]))
    n = sum(len(p) for p in profiles)
    kw = {}
    if with_optional:
        kw = dict(stamps=np.cumsum(rng.uniform(0.001, 0.01, P)), intensity=rng.uniform(0, 1, n).astype(np.float32),
                  labels=rng.integers(0, 3, n))
    scan = Scan.from_profiles(poses, profiles, meta={"sensor": sensor_meta(GOCATOR_2350), "note": "test"})
    return Scan(scan.poses, scan.points, scan.offsets, scan.meta, **kw)


def save_raw(path, **arrays):
    np.savez(path, **arrays)
    return path


def raw_arrays(scan):
    a = {"poses": scan.poses, "points": scan.points, "offsets": scan.offsets, "meta": np.array(json.dumps(scan.meta))}
    return a


# ---- .npz round trip ------------------------------------------------------------------------


def test_writing_and_reading_a_scan_gives_bit_identical_arrays(tmp_path):
    scan = make_scan(np.random.default_rng(1))
    back = read_scan(write_scan(scan, tmp_path / "s.npz"))
    for name in ("poses", "points", "offsets", "stamps", "intensity", "labels"):
        a, b = getattr(scan, name), getattr(back, name)
        assert a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes(), name
    assert back.meta == scan.meta
    assert back.meta["format"] == "bimadapt-scan" and back.meta["version"] == 1 and back.meta["units"] == "mm"
    assert back.dropped_points == 0 and back.empty_profiles == 1 and back.source == str(tmp_path / "s.npz")


def test_a_scan_file_holds_exactly_the_contract_arrays(tmp_path):
    scan = make_scan(np.random.default_rng(2), with_optional=False)
    write_scan(scan, tmp_path / "s.npz")
    with np.load(tmp_path / "s.npz", allow_pickle=False) as z:
        assert sorted(z.files) == ["meta", "offsets", "points", "poses"]
        assert z["poses"].dtype == np.float64 and z["offsets"].dtype == np.int64 and z["points"].shape[1] == 2
        assert json.loads(str(z["meta"]))["format"] == "bimadapt-scan"


def test_a_scan_without_profiles_round_trips(tmp_path):
    scan = Scan(np.zeros((0, 4, 4)), np.zeros((0, 2)), np.zeros(1, np.int64))
    back = read_scan(write_scan(scan, tmp_path / "e.npz"))
    assert back.n_profiles == 0 and back.n_points == 0 and back.empty_profiles == 0


def test_world_points_are_the_sensor_pose_applied_to_x_0_z(tmp_path):
    scan = make_scan(np.random.default_rng(3))
    for i in (0, 5, 11):
        p = scan.profile(i)
        expected = transform_points(scan.poses[i], np.column_stack([p[:, 0], np.zeros(len(p)), p[:, 1]]))
        np.testing.assert_allclose(scan.world_points(i), expected, atol=1e-9)
    allw = scan.all_world_points()
    np.testing.assert_allclose(allw[scan.offsets[5] : scan.offsets[6]], scan.world_points(5), atol=1e-12)
    assert scan.world_points(3).shape == (0, 3)


def test_iterating_a_scan_yields_each_pose_with_its_profile():
    scan = make_scan(np.random.default_rng(4))
    items = list(scan)
    assert len(items) == len(scan) == scan.n_profiles
    for i, (T, p) in enumerate(items):
        assert np.array_equal(T, scan.poses[i]) and np.array_equal(p, scan.profile(i))
    with pytest.raises(IndexError):
        scan.profile(scan.n_profiles)


def test_building_a_scan_with_mismatched_arrays_names_the_array():
    poses = random_poses(np.random.default_rng(5), 3)
    with pytest.raises(ValueError, match="offsets"):
        Scan(poses, np.zeros((4, 2)), np.array([0, 1, 4]))
    with pytest.raises(ValueError, match="points"):
        Scan(poses, np.zeros((4, 3)), np.array([0, 1, 2, 4]))
    with pytest.raises(ValueError, match="stamps"):
        Scan(poses, np.zeros((4, 2)), np.array([0, 1, 2, 4]), stamps=np.zeros(2))
    with pytest.raises(ValueError, match="points"):
        Scan(poses, np.array([[0, 1], [np.nan, 2], [1, 1], [2, 2]]), np.array([0, 1, 2, 4]))
    with pytest.raises(ValueError, match="format"):
        Scan(poses, np.zeros((4, 2)), np.array([0, 1, 2, 4]), meta={"format": "other"})


def test_writing_never_leaves_a_partial_file(tmp_path, monkeypatch):
    scan = make_scan(np.random.default_rng(6))
    target = write_scan(scan, tmp_path / "s.npz")
    before = target.read_bytes()

    def broken_savez(f, **arrays):
        f.write(b"PK\x03\x04 half a zip")
        raise OSError("disk full")

    monkeypatch.setattr(np, "savez", broken_savez)
    with pytest.raises(OSError, match="disk full"):
        write_scan(scan, target)
    assert target.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.npz"]


# ---- .npz bad input -------------------------------------------------------------------------


def test_reading_a_missing_file_names_it(tmp_path):
    with pytest.raises(ScanFileError, match="nothere.npz"):
        read_scan(tmp_path / "nothere.npz")


def test_reading_a_file_that_is_not_a_zip_fails_cleanly(tmp_path):
    (tmp_path / "junk.npz").write_bytes(b"this is not a zip file at all")
    with pytest.raises(ScanFileError, match="junk.npz"):
        read_scan(tmp_path / "junk.npz")


def test_rejecting_a_scan_with_a_missing_array(tmp_path):
    a = raw_arrays(make_scan(np.random.default_rng(7), with_optional=False))
    del a["offsets"]
    with pytest.raises(ScanFileError, match=r"m\.npz.*'offsets'"):
        read_scan(save_raw(tmp_path / "m.npz", **a))


@pytest.mark.parametrize(
    "meta, pattern",
    [
        ({"version": 1, "units": "mm"}, "no 'format'"),
        ({"format": "other-scan", "version": 1}, "format is 'other-scan'"),
        ({"format": "bimadapt-scan"}, "no 'version'"),
        ({"format": "bimadapt-scan", "version": 2}, "version 2"),
        ({"format": "bimadapt-scan", "version": 1, "units": "m"}, "units"),
    ],
)
def test_rejecting_a_scan_of_a_wrong_format_or_version(tmp_path, meta, pattern):
    a = raw_arrays(make_scan(np.random.default_rng(8), with_optional=False))
    a["meta"] = np.array(json.dumps(meta))
    with pytest.raises(ScanFileError, match=pattern):
        read_scan(save_raw(tmp_path / "f.npz", **a))


def test_rejecting_meta_that_is_not_json(tmp_path):
    a = raw_arrays(make_scan(np.random.default_rng(9), with_optional=False))
    a["meta"] = np.array("{not json")
    with pytest.raises(ScanFileError, match="'meta' is not valid JSON"):
        read_scan(save_raw(tmp_path / "j.npz", **a))


def test_rejecting_a_pickled_object_array(tmp_path):
    a = raw_arrays(make_scan(np.random.default_rng(10), with_optional=False))
    a["meta"] = np.array([{"format": "bimadapt-scan"}], dtype=object)
    with pytest.raises(ScanFileError, match="pickled"):
        read_scan(save_raw(tmp_path / "p.npz", **a))


def test_a_file_that_is_not_a_zip_archive_is_named_as_not_a_scan(tmp_path):
    p = tmp_path / "junk.npz"
    p.write_text("junk")
    with pytest.raises(ScanFileError, match=r"junk\.npz: not an \.npz scan \(not a zip archive\)"):
        read_scan(p)


def test_rejecting_a_non_rigid_pose_names_the_profile(tmp_path):
    scan = make_scan(np.random.default_rng(11), with_optional=False)
    a = raw_arrays(scan)
    a["poses"] = scan.poses.copy()
    a["poses"][7, :3, :3] *= 1.01
    with pytest.raises(ScanFileError, match=r"r\.npz.*profile 7 is not a rigid"):
        read_scan(save_raw(tmp_path / "r.npz", **a))


@pytest.mark.parametrize("name, length", [("stamps", "P"), ("intensity", "N"), ("labels", "N")])
def test_rejecting_optional_arrays_of_the_wrong_length(tmp_path, name, length):
    scan = make_scan(np.random.default_rng(12), with_optional=False)
    a = raw_arrays(scan)
    n = (scan.n_profiles if length == "P" else scan.n_points) + 1
    a[name] = np.zeros(n, np.int64 if name == "labels" else np.float64)
    with pytest.raises(ScanFileError, match=f"'{name}'"):
        read_scan(save_raw(tmp_path / "o.npz", **a))


def test_rejecting_offsets_that_are_not_monotone(tmp_path):
    scan = make_scan(np.random.default_rng(13), with_optional=False)
    a = raw_arrays(scan)
    off = scan.offsets.copy()
    off[4], off[5] = off[5], off[4]
    off[5] = off[4] - 1
    a["offsets"] = off
    with pytest.raises(ScanFileError, match="not monotone at profile 4"):
        read_scan(save_raw(tmp_path / "n.npz", **a))


def test_rejecting_offsets_that_do_not_cover_the_points(tmp_path):
    scan = make_scan(np.random.default_rng(14), with_optional=False)
    a = raw_arrays(scan)
    a["offsets"] = scan.offsets.copy()
    a["offsets"][-1] -= 1
    with pytest.raises(ScanFileError, match="must end at the number of points"):
        read_scan(save_raw(tmp_path / "c.npz", **a))
    a["offsets"] = scan.offsets[:-1]
    with pytest.raises(ScanFileError, match=r"'offsets' must be \(P\+1,\)"):
        read_scan(save_raw(tmp_path / "c.npz", **a))


def test_nan_points_are_dropped_and_counted_and_empty_profiles_kept(tmp_path):
    rng = np.random.default_rng(15)
    scan = make_scan(rng, empty=())
    a = raw_arrays(scan)
    a.update(stamps=scan.stamps, intensity=scan.intensity, labels=scan.labels)
    pts = scan.points.copy()
    pts[scan.offsets[2] + 1, 0] = np.nan  # one point of profile 2
    pts[scan.offsets[5] + 2, 1] = np.inf
    pts[scan.offsets[8] : scan.offsets[9]] = np.nan  # all of profile 8
    a["points"] = pts
    back = read_scan(save_raw(tmp_path / "nan.npz", **a))
    n8 = scan.offsets[9] - scan.offsets[8]
    assert back.dropped_points == n8 + 2
    assert back.n_profiles == scan.n_profiles and back.empty_profiles == 1 and len(back.profile(8)) == 0
    keep = np.isfinite(pts).all(axis=1)
    assert np.array_equal(back.points, pts[keep])
    assert np.array_equal(back.intensity, scan.intensity[keep]) and np.array_equal(back.labels, scan.labels[keep])
    assert np.array_equal(back.profile(2), np.delete(scan.profile(2), 1, axis=0))
    assert np.array_equal(back.profile(9), scan.profile(9))


# ---- truth sidecar --------------------------------------------------------------------------


def test_the_truth_sidecar_sits_beside_the_scan_and_round_trips(tmp_path):
    truth = {"T_world_workpiece": {"A": np.eye(4)}, "width_mm": np.array([4.0, np.nan]), "n": np.int64(3)}
    p = write_truth(truth, tmp_path / "straight.npz")
    assert p == tmp_path / "straight.truth.json" == truth_path(tmp_path / "straight.npz")
    back = read_truth(tmp_path / "straight.npz")
    assert back == {"T_world_workpiece": {"A": np.eye(4).tolist()}, "width_mm": [4.0, None], "n": 3}
    json.loads(p.read_text())  # strict JSON


def test_reading_a_missing_or_broken_truth_sidecar_names_it(tmp_path):
    with pytest.raises(ScanFileError, match="x.truth.json"):
        read_truth(tmp_path / "x.npz")
    (tmp_path / "y.truth.json").write_text("[1, 2]")
    with pytest.raises(ScanFileError, match="JSON object"):
        read_truth(tmp_path / "y.npz")
    (tmp_path / "z.truth.json").write_text("{oops")
    with pytest.raises(ScanFileError, match="not valid JSON"):
        read_truth(tmp_path / "z.npz")


# ---- profile CSV ----------------------------------------------------------------------------


def test_profile_csv_round_trip_is_exact(tmp_path):
    scan = make_scan(np.random.default_rng(16))
    csv, poses_csv = write_profiles_csv(scan, tmp_path / "s.csv")
    assert poses_csv.name == "s.poses.csv"
    assert csv.read_text().splitlines()[0] == "profile,x_mm,z_mm,intensity"
    assert poses_csv.read_text().splitlines()[0].endswith("t33,stamp_s")
    back = read_profiles_csv(csv, sensor={"name": "gocator2350"})
    assert np.array_equal(back.poses, scan.poses) and np.array_equal(back.points, scan.points)
    assert np.array_equal(back.offsets, scan.offsets) and np.array_equal(back.stamps, scan.stamps)
    assert np.array_equal(back.intensity, scan.intensity.astype(np.float64))
    assert back.empty_profiles == 1 and back.meta["sensor"] == {"name": "gocator2350"}


def test_profile_csv_rows_may_come_in_any_order(tmp_path):
    scan = make_scan(np.random.default_rng(17), with_optional=False)
    csv, _ = write_profiles_csv(scan, tmp_path / "s.csv")
    lines = csv.read_text().splitlines()
    rows = lines[1:]
    np.random.default_rng(0).shuffle(rows)
    csv.write_text("\n".join([lines[0]] + rows) + "\n")
    back = read_profiles_csv(csv)
    for i in range(scan.n_profiles):
        assert sorted(map(tuple, back.profile(i))) == sorted(map(tuple, scan.profile(i)))


def _write_csv_pair(tmp_path, rows, pose_rows, header="profile,x_mm,z_mm"):
    (tmp_path / "b.csv").write_text("\n".join([header] + rows) + "\n")
    ph = "profile," + ",".join(f"t{r}{c}" for r in range(4) for c in range(4))
    eye = ",".join(str(v) for v in np.eye(4).ravel())
    (tmp_path / "b.poses.csv").write_text("\n".join([ph] + [f"{i},{eye}" if isinstance(i, int) else i for i in pose_rows]) + "\n")
    return tmp_path / "b.csv"


def test_rejecting_a_profile_csv_with_a_wrong_header(tmp_path):
    p = _write_csv_pair(tmp_path, ["0,1,2"], [0], header="idx,x,z")
    with pytest.raises(ScanFileError, match=r"b\.csv: header must be 'profile,x_mm,z_mm'"):
        read_profiles_csv(p)


def test_rejecting_a_profile_csv_with_a_non_numeric_row(tmp_path):
    p = _write_csv_pair(tmp_path, ["0,1,2", "0,abc,2"], [0])
    with pytest.raises(ScanFileError, match=r"b\.csv: unreadable row"):
        read_profiles_csv(p)


def test_rejecting_a_profile_csv_row_of_a_profile_without_pose(tmp_path):
    p = _write_csv_pair(tmp_path, ["0,1,2", "3,1,2"], [0, 1])
    with pytest.raises(ScanFileError, match=r"line 3: profile 3 has no pose"):
        read_profiles_csv(p)
    p = _write_csv_pair(tmp_path, ["0.5,1,2"], [0])
    with pytest.raises(ScanFileError, match="not an integer"):
        read_profiles_csv(p)


def test_rejecting_a_pose_sidecar_out_of_order_or_missing(tmp_path):
    p = _write_csv_pair(tmp_path, ["0,1,2"], [0, 2])
    with pytest.raises(ScanFileError, match=r"b\.poses\.csv: line 3: profile 2, expected 1"):
        read_profiles_csv(p)
    (tmp_path / "b.poses.csv").unlink()
    with pytest.raises(ScanFileError, match=r"b\.poses\.csv: no such file"):
        read_profiles_csv(p)


def test_rejecting_a_non_rigid_pose_in_the_pose_sidecar(tmp_path):
    bad = "1," + ",".join(str(v) for v in (2 * np.eye(4)).ravel())
    p = _write_csv_pair(tmp_path, ["0,1,2", "1,1,2"], [0, bad])
    with pytest.raises(ScanFileError, match="profile 1 is not a rigid"):
        read_profiles_csv(p)


def test_a_profile_csv_with_nan_points_and_no_rows_for_a_profile(tmp_path):
    p = _write_csv_pair(tmp_path, ["0,1,2", "0,nan,2", "2,3,4"], [0, 1, 2])
    back = read_profiles_csv(p)
    assert back.dropped_points == 1 and back.empty_profiles == 1
    assert np.array_equal(back.offsets, [0, 1, 1, 2])


# ---- slicing, PLY / PCD ---------------------------------------------------------------------


def straight_plan_poses(rng, P=30, step=2.0, tilt_deg=0.0):
    """Poses along a random line every ``step`` mm, sensor +y along the line."""
    base = random_pose(rng, 300.0)
    poses = np.repeat(base[None], P, axis=0)
    poses[:, :3, 3] += np.arange(P)[:, None] * step * base[:3, 1]
    if tilt_deg:
        from scipy.spatial.transform import Rotation

        for i in range(P):
            poses[i, :3, :3] = poses[i, :3, :3] @ Rotation.from_euler("z", tilt_deg * rng.uniform(-1, 1), degrees=True).as_matrix()
    return poses


def test_slicing_parallel_planes_matches_the_naive_reference_exactly():
    rng = np.random.default_rng(18)
    for tilt in (0.0, 1e-7):  # exactly parallel, and parallel within TOL.angle_deg
        poses = straight_plan_poses(rng, tilt_deg=tilt)
        centre = poses[len(poses) // 2, :3, 3]
        cloud = centre + rng.uniform(-100, 100, (20000, 3))
        fast = slice_points(cloud, poses, 2.0)
        ref = slice_naive(cloud, poses, 2.0)
        for a, b in zip(fast, ref):
            assert np.array_equal(a, b)
        assert fast[0].shape[0] > 1000


def test_slicing_non_parallel_planes_keeps_only_points_in_each_slab():
    rng = np.random.default_rng(19)
    poses = straight_plan_poses(rng, P=10, tilt_deg=20.0)
    cloud = poses[5, :3, 3] + rng.uniform(-60, 60, (5000, 3))
    pts, off, src = slice_points(cloud, poses, 1.0)
    assert off[-1] == len(pts) == len(src) > 0
    for i in range(10):
        local = transform_points(np.linalg.inv(poses[i]), cloud[src[off[i] : off[i + 1]]])
        assert np.all(np.abs(local[:, 1]) <= 0.5)
        np.testing.assert_allclose(local[:, [0, 2]], pts[off[i] : off[i + 1]], atol=1e-9)
        assert np.all(np.diff(pts[off[i] : off[i + 1], 0]) >= 0)


@pytest.mark.parametrize("suffix, atol", [(".ply", 1e-9), (".pcd", 1e-9)])
def test_exporting_a_scan_to_a_point_cloud_and_slicing_it_back_gives_the_profiles(tmp_path, suffix, atol):
    rng = np.random.default_rng(20)
    poses = straight_plan_poses(rng, P=15)
    profiles = [np.column_stack([np.sort(rng.uniform(-50, 50, 30)), rng.uniform(400, 600, 30)]) for _ in poses]
    profiles[4] = np.zeros((0, 2))
    scan = Scan.from_profiles(poses, profiles)
    path = write_point_cloud(scan, tmp_path / f"cloud{suffix}")
    assert sorted(p.name for p in tmp_path.iterdir()) == [f"cloud{suffix}"]
    plan = CollectionPlan("J", GOCATOR_2350, 2.0, 500.0, np.arange(15) * 2.0, poses, poses)
    back = read_point_cloud(path, plan)
    assert back.n_profiles == 15 and back.empty_profiles == 1
    assert np.array_equal(back.offsets, scan.offsets)
    np.testing.assert_allclose(back.points, scan.points, atol=atol)
    assert back.meta["slab_mm"] == 2.0 and back.meta["sensor"]["name"] == "gocator2350"


def test_importing_a_cloud_with_the_field_of_view_drops_points_the_sensor_cannot_see(tmp_path):
    rng = np.random.default_rng(21)
    poses = straight_plan_poses(rng, P=3)
    prof = np.array([[0.0, 500.0], [10.0, 200.0], [300.0, 500.0], [-20.0, 650.0]])  # 2nd too near, 3rd too wide
    scan = Scan.from_profiles(poses, [prof] * 3)
    path = write_point_cloud(scan, tmp_path / "c.ply")
    plan = CollectionPlan("J", GOCATOR_2350, 2.0, 500.0, np.arange(3) * 2.0, poses, poses)
    back = read_point_cloud(path, plan, SliceOptions(field_of_view=True))
    np.testing.assert_allclose(back.profile(1), [[-20.0, 650.0], [0.0, 500.0]], atol=1e-9)


def test_rejecting_point_clouds_that_are_missing_empty_or_of_another_type(tmp_path):
    poses = straight_plan_poses(np.random.default_rng(22), P=2)
    plan = CollectionPlan("J", GOCATOR_2350, 2.0, 500.0, np.arange(2) * 2.0, poses, poses)
    with pytest.raises(ScanFileError, match="nope.ply: no such"):
        read_point_cloud(tmp_path / "nope.ply", plan)
    (tmp_path / "bad.ply").write_text("garbage, not a ply header\n")
    with pytest.raises(ScanFileError, match="bad.ply: holds no points"):
        read_point_cloud(tmp_path / "bad.ply", plan)
    (tmp_path / "c.xyzrgb").write_text("1 2 3\n")
    with pytest.raises(ScanFileError, match=r"\.ply or \.pcd"):
        read_point_cloud(tmp_path / "c.xyzrgb", plan)


def test_a_npz_file_is_a_zip_without_pickles(tmp_path):
    p = write_scan(make_scan(np.random.default_rng(23)), tmp_path / "s.npz")
    with zipfile.ZipFile(p) as z:
        assert sorted(z.namelist()) == sorted(f"{n}.npy" for n in ("poses", "points", "offsets", "meta", "stamps", "intensity", "labels"))


def test_a_profile_csv_of_empty_profiles_round_trips(tmp_path, recwarn):
    poses = random_poses(np.random.default_rng(24), 3)
    scan = Scan(poses, np.zeros((0, 2)), np.zeros(4, np.int64))
    back = read_profiles_csv(write_profiles_csv(scan, tmp_path / "e.csv")[0])
    assert back.n_profiles == 3 and back.n_points == 0 and back.empty_profiles == 3
    assert np.array_equal(back.poses, poses) and not [w for w in recwarn if "no data" in str(w.message)]


def test_the_vectorised_rigidity_check_agrees_with_frames_is_rigid():
    from bimadapt.frames import is_rigid
    from bimadapt.sense.scanfile import _rigid_mask

    rng = np.random.default_rng(25)
    T = random_poses(rng, 400)
    k = rng.integers(0, 4, 400)
    T[k == 1, :3, :3] *= 1 + rng.choice([-1, 1], (np.sum(k == 1), 1, 1)) * rng.uniform(1e-7, 1e-5, (np.sum(k == 1), 1, 1))
    T[k == 2, 3, :3] += rng.uniform(-2e-6, 2e-6, (np.sum(k == 2), 3))
    T[k == 3, :3, 0] *= -1  # a reflection
    assert np.array_equal(_rigid_mask(T), np.array([is_rigid(t) for t in T]))
    assert 0 < _rigid_mask(T).sum() < 400


def test_slicing_ignores_non_finite_cloud_points_and_indexes_the_callers_array():
    rng = np.random.default_rng(26)
    poses = straight_plan_poses(rng, P=5)
    cloud = poses[2, :3, 3] + rng.uniform(-20, 20, (3000, 3))
    cloud[::7, 1] = np.nan
    pts, off, src = slice_points(cloud, poses, 2.0)
    assert np.isfinite(cloud[src]).all() and len(src) > 0
    for i in range(5):
        local = transform_points(np.linalg.inv(poses[i]), cloud[src[off[i] : off[i + 1]]])
        np.testing.assert_allclose(local[:, [0, 2]], pts[off[i] : off[i + 1]], atol=1e-9)
