from pathlib import Path

import numpy as np
import pytest

from bimadapt.errors import ModelFileError
from bimadapt.localize.errors import SiteModelError
from bimadapt.localize.site import grade_z_mm, load_site, query_site

ROOT = Path(__file__).resolve().parents[2]
SAMPLE = ROOT / "ifc_samples" / "sites" / "trench_site.ifc"


@pytest.fixture(scope="module")
def site():
    return load_site(SAMPLE)


def test_the_sample_site_has_a_design_grade_and_two_utilities(site):
    assert len(site.grades) == 1
    kinds = sorted((u.surface.ifc_class, u.width_mm) for u in site.utilities)
    assert kinds == [("IfcCableSegment", pytest.approx(50.0)), ("IfcPipeSegment", pytest.approx(200.0))]


def test_the_grade_follows_the_trench_profile_in_mm(site):
    assert grade_z_mm(site, [5000.0, 0.0]) == pytest.approx(-1550.0)
    assert grade_z_mm(site, [5000.0, 3000.0]) == pytest.approx(-50.0)
    assert grade_z_mm(site, [5000.0, 1000.0]) == pytest.approx(-50.0 - 750.0)
    assert np.isnan(grade_z_mm(site, [25000.0, 0.0]))


def test_a_tooth_above_grade_is_cut_and_below_it_fill(site):
    above, below = query_site(site, [5000.0, 0.0, -1500.0]), query_site(site, [5000.0, 0.0, -1600.0])
    assert above.grade_deviation_mm == pytest.approx(50.0) and above.cut_fill == "cut"
    assert below.grade_deviation_mm == pytest.approx(-50.0) and below.cut_fill == "fill"
    assert query_site(site, [25000.0, 0.0, 0.0]).cut_fill == "off_grade"


def test_a_tooth_inside_the_zone_of_the_gas_main_warns(site):
    # the main's top is at z = -0.12 - 1.9 + 0.1 m = -1920 mm
    near, far = query_site(site, [12000.0, 0.0, -1500.0]), query_site(site, [12000.0, 0.0, -1400.0])
    assert near.utility_name == "Gas main DN200" and near.utility_distance_mm == pytest.approx(420.0, abs=1.0) and near.warning
    assert far.utility_distance_mm == pytest.approx(520.0, abs=1.0) and not far.warning


def test_the_zone_of_a_thin_cable_is_its_width_plus_450_mm_each_side(site):
    z = -30.0 - 800.0  # cable axis at x = 3 m
    inside = query_site(site, [3000.0, 2200.0 - 25.0 - 440.0, z])
    outside = query_site(site, [3000.0, 2200.0 - 25.0 - 460.0, z])
    assert inside.warning and not outside.warning


def test_a_tooth_inside_a_utility_is_at_distance_zero(site):
    assert query_site(site, [12000.0, 1000.0, -2020.0]).utility_distance_mm == 0.0


def test_a_site_model_without_a_design_grade_is_refused(tmp_path):
    import ifcopenshell.api.project
    import ifcopenshell.api.root

    f = ifcopenshell.api.project.create_file(version="IFC4")
    ifcopenshell.api.root.create_entity(f, ifc_class="IfcProject", name="p")
    p = tmp_path / "nograde.ifc"
    f.write(str(p))
    with pytest.raises(SiteModelError, match="nograde.ifc.*design grade"):
        load_site(p)


def test_a_broken_site_file_is_refused_naming_it(tmp_path):
    p = tmp_path / "broken.ifc"
    p.write_text("ISO-10303-21;\nHEADER;\n")
    with pytest.raises(ModelFileError, match="broken.ifc"):
        load_site(p)


def test_the_sample_is_regenerated_byte_identically(tmp_path):
    import importlib.util

    spec = importlib.util.spec_from_file_location("make_site_sample", ROOT / "scripts" / "make_site_sample.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    out = tmp_path / "trench_site.ifc"
    mod.build(out)
    assert out.read_bytes() == SAMPLE.read_bytes()
