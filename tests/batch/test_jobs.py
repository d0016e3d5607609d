"""The batch's naming rules, job hash and manifest (bimadapt.batch.jobs)."""

import datetime
import json

import pytest

from bimadapt.batch.jobs import (BatchOptions, complete_result, created_for, find_scan, job_hash, read_manifest,
                                 safe_name)


def test_a_usd_prim_path_becomes_a_folder_name_without_slashes():
    assert safe_name("/World/Joints/specimen_butt_joint_joint") == "World_Joints_specimen_butt_joint_joint"


def test_an_ifc_globalid_keeps_its_safe_characters_and_loses_the_dollar():
    assert safe_name("0bqxiE3c1L39JWEdM$$aFU") == "0bqxiE3c1L39JWEdM__aFU"
    assert safe_name("1pbe48e0TOyAqG_LifLW1E") == "1pbe48e0TOyAqG_LifLW1E"


def test_sanitized_names_never_climb_out_of_their_folder_or_hide():
    for name in ("..", "../x", ".hidden", "a/../b", "", "/", "x y:z*?<>|\\"):
        s = safe_name(name)
        assert s and not s.startswith(".") and "/" not in s and "\\" not in s and s not in (".", "..")
    assert safe_name("x y:z") == "x_y_z"


def test_rejecting_a_joint_id_that_is_not_a_string():
    with pytest.raises(ValueError, match="name"):
        safe_name(42)


def test_a_scan_in_the_models_folder_wins_over_a_flat_one(tmp_path):
    (tmp_path / "site_a").mkdir()
    (tmp_path / "site_a" / "J1.npz").write_bytes(b"a")
    (tmp_path / "J1.npz").write_bytes(b"flat")
    assert find_scan(tmp_path, "site_a", "J1") == tmp_path / "site_a" / "J1.npz"
    assert find_scan(tmp_path, "site_b", "J1") == tmp_path / "J1.npz"
    assert find_scan(tmp_path, "site_a", "J2") is None


def _hash(**change):
    args = dict(version="0.1.0", model_sha256="m" * 64, model_name="a.ifc", scan_sha256="s" * 64, scan_name="J.npz",
                cell_sha256="c" * 64, cell_name="cell.toml", joint_id="J", options=BatchOptions())
    args.update(change)
    return job_hash(**args)


def test_the_job_hash_changes_with_every_input_and_not_with_the_retry_count():
    base = _hash()
    assert base == _hash()
    changed = [_hash(version="0.2.0"), _hash(model_sha256="n" * 64), _hash(scan_sha256="t" * 64),
               _hash(cell_sha256="d" * 64), _hash(joint_id="K"), _hash(model_name="b.ifc"),
               _hash(options=BatchOptions(force=True))]
    assert len({base, *changed}) == len(changed) + 1
    assert _hash(options=BatchOptions(retries=5)) == base


def test_the_created_time_is_when_the_inputs_last_changed(tmp_path):
    import os

    a, b = tmp_path / "a.ifc", tmp_path / "b.npz"
    a.write_text("a"), b.write_text("b")
    os.utime(a, (1_700_000_000, 1_700_000_000))
    os.utime(b, (1_800_000_000.7, 1_800_000_000.7))
    t = datetime.datetime.fromisoformat(created_for(a, b, None))
    assert t == datetime.datetime.fromtimestamp(1_800_000_000, tz=datetime.timezone.utc)
    assert created_for(a) == "2023-11-14T22:13:20+00:00"


def test_a_folder_without_a_manifest_or_with_another_hash_is_not_complete(tmp_path):
    from bimadapt.batch.jobs import MANIFEST, MANIFEST_FORMAT, Job, sha256_file

    out = tmp_path / "m" / "J"
    out.mkdir(parents=True)
    (out / "plan.json").write_text("{}\n")
    job = Job(model="m.ifc", model_folder="m", joint_id="J", folder="J", scan="J.npz", cell=None, out_dir=str(out),
              job_hash="h1", created="2001-01-01T00:00:00+00:00")
    assert complete_result(job) is None
    manifest = {"format": MANIFEST_FORMAT, "version": 1, "job_hash": "h1", "result": {"status": "ok"},
                "files": {"plan.json": sha256_file(out / "plan.json")}}
    (out / MANIFEST).write_text(json.dumps(manifest))
    assert complete_result(job) == {"status": "ok"}
    assert complete_result(Job(**{**job.__dict__, "job_hash": "h2"})) is None
    (out / "plan.json").write_text("{\"half\": \n")
    assert complete_result(job) is None
    (out / MANIFEST).write_text("{not json")
    assert read_manifest(out) is None and complete_result(job) is None
