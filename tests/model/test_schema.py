import json
from pathlib import Path

from bimadapt.model import schema as S

ROOT = Path(__file__).resolve().parents[2]


def test_the_shipped_ids_is_what_the_schema_generates():
    assert (ROOT / "ifc_samples" / "bimadapt.ids").read_text(encoding="utf-8") == S.ids_xml()


def test_the_shipped_usd_schema_is_what_the_schema_generates():
    here = ROOT / "core" / "bimadapt" / "model" / "usdschema"
    assert (here / "generatedSchema.usda").read_text() == S.generated_schema_usda() + "\n"
    assert json.loads((here / "plugInfo.json").read_text()) == S.plug_info()


def test_the_metadata_docs_are_what_the_schema_generates():
    assert (ROOT / "docs" / "metadata.md").read_text() == S.metadata_markdown() + "\n"


def test_no_property_set_uses_a_reserved_prefix():
    for name in S.PSETS:
        assert not name.startswith(("Pset_", "Qto_")) and name.startswith(S.PREFIX)


def test_every_quantity_names_its_unit_and_every_enum_its_values():
    for p in S.PROPERTIES:
        assert p.doc
        if p.quantity in ("length", "angle", "fixed"):
            assert p.unit, p.name
        if p.kind == "enum":
            assert p.enum and (p.default is None or p.default in p.enum)


def test_the_ids_is_valid_ids_1_0():
    from ifctester import ids

    doc = ids.from_string(S.ids_xml())  # validates against the IDS 1.0 XSD
    assert len(doc.specifications) == len(S.PSETS)


def test_every_tolerance_is_a_bounded_value():
    for p in S.props(S.PREFIX + "ProcessTolerances") + S.props(S.PREFIX + "ConstructionTolerances"):
        assert p.kind == "bounded"


def test_the_usd_schema_registers_and_defines_every_attribute():
    from bimadapt.model.usd import register_schema

    register_schema()
    from pxr import Usd

    reg = Usd.SchemaRegistry()
    for pset in S.PSETS.values():
        d = reg.FindAppliedAPIPrimDefinition(pset.usd_api)
        assert d is not None, pset.usd_api
        names = set(d.GetPropertyNames())
        for p in S.props(pset.name):
            assert p.usd_name in names
