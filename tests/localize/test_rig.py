import copy

import pytest

from bimadapt.localize.errors import RigFileError
from bimadapt.localize.rig import load_rig, rig_from_dict, rig_to_dict, save_rig
from bimadapt.localize.simulate import Scenario, SimulationOptions


@pytest.fixture(scope="module")
def rig_dict():
    return rig_to_dict(Scenario(SimulationOptions(source="key_marker")).rig())


def test_a_rig_round_trips_through_its_file(tmp_path):
    rig = Scenario(SimulationOptions()).rig()
    save_rig(rig, tmp_path / "rig.json")
    back = load_rig(tmp_path / "rig.json")
    assert [m.name for m in back.markers] == [m.name for m in rig.markers]
    assert back.cameras[0].camera == rig.cameras[0].camera
    assert abs(back.cameras[0].T_site_camera - rig.cameras[0].T_site_camera).max() < 1e-3
    assert back.source == "cable_potentiometer" and back.mapping is None


def _bad(d, match):
    with pytest.raises(RigFileError, match=match):
        rig_from_dict(d, "rig.json")


def test_a_tag_id_used_by_two_markers_is_refused(rig_dict):
    d = copy.deepcopy(rig_dict)
    d["markers"][1]["tags"][0]["id"] = d["markers"][0]["tags"][0]["id"]
    _bad(d, "tag id 3 is also in marker 'stick'")


def test_a_sentinel_without_a_site_pose_is_refused(rig_dict):
    d = copy.deepcopy(rig_dict)
    d["markers"].append({"name": "s1", "role": "sentinel", "id": 40, "size_mm": 584.0})
    _bad(d, "sentinel marker needs 'site_xyzabc'")


def test_cluster_cameras_without_a_sentinel_are_refused(rig_dict):
    d = copy.deepcopy(rig_dict)
    d["cameras"][0]["cluster_xyzabc"] = d["cameras"][0].pop("site_xyzabc")
    _bad(d, "need at least one sentinel")


def test_a_camera_both_on_a_tripod_and_in_the_cluster_is_refused(rig_dict):
    d = copy.deepcopy(rig_dict)
    d["cameras"][0]["cluster_xyzabc"] = [0, 0, 0, 0, 0, 0]
    _bad(d, "exactly one of")


def test_a_key_marker_source_without_a_key_marker_is_refused(rig_dict):
    d = copy.deepcopy(rig_dict)
    d["markers"] = [m for m in d["markers"] if m["role"] != "key"]
    _bad(d, "needs a marker with role 'key'")


def test_a_mapping_for_another_input_is_refused(rig_dict, tmp_path):
    d = copy.deepcopy(rig_dict)
    d["bucket_angle"]["mapping"] = {"input": "stroke_mm", "axis": [0, 1, 0], "point_mm": [0, 0, 0],
                                    "T_ref": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]],
                                    "knots": [0, 0, 0, 0, 1, 1, 1, 1], "coefficients": [0, 0, 0, 0], "u_range": [0, 1]}
    _bad(d, "mapping's input is 'stroke_mm'")


def test_an_uncalibrated_camera_in_a_rig_is_refused(rig_dict):
    d = copy.deepcopy(rig_dict)
    d["cameras"][0]["camera"]["calibrated"] = False
    _bad(d, "not calibrated")


def test_a_rig_without_a_stick_marker_is_refused(rig_dict):
    d = copy.deepcopy(rig_dict)
    d["markers"] = [m for m in d["markers"] if m["role"] != "stick"]
    _bad(d, "no marker with role 'stick'")


def test_an_unknown_role_or_source_is_refused(rig_dict):
    d = copy.deepcopy(rig_dict)
    d["markers"][0]["role"] = "boom"
    _bad(d, "role must be one of")
    d = copy.deepcopy(rig_dict)
    d["bucket_angle"]["source"] = "gps"
    _bad(d, "bucket_angle.source")


def test_a_rig_file_that_is_not_json_is_refused(tmp_path):
    p = tmp_path / "rig.json"
    p.write_text("{not json")
    with pytest.raises(RigFileError, match="rig.json"):
        load_rig(p)
