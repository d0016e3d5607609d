"""ifcopenshell.validate's EXPRESS rules, compiled once and cached on disk (model/express.py, issue 16)."""

import ifcopenshell
import ifcopenshell.express.rule_executor as rx
import ifcopenshell.validate as iv
import pytest

from bimadapt.model import express


@pytest.fixture(scope="module")
def compiled():
    """The IFC4 rules compiled once for this module (compiling costs about 4 s of CPU)."""
    return express.compile_rules("IFC4", express._rules_source("IFC4").read_text())


@pytest.fixture
def cache(tmp_path, monkeypatch, compiled):
    """An empty cache folder, no rules compiled in this process yet; compile_rules gives the module's
    compiled rules and counts its calls (``cache.compiled``)."""
    monkeypatch.setenv("BIMADAPT_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setattr(express, "_MEMO", {})
    calls = []
    monkeypatch.setattr(express, "compile_rules", lambda schema, source: calls.append(schema) or compiled)
    folder = tmp_path / "cache" / "express"
    return folder, calls


def _broken_model():
    """An IFC4 file breaking WHERE rules: a zero direction, a wrongly sized placement."""
    f = ifcopenshell.file(schema="IFC4")
    f.createIfcDirection((0.0, 0.0, 0.0))
    f.createIfcAxis2Placement3D(f.createIfcCartesianPoint((0.0, 0.0)), None, None)
    return f


def _statements(f, cached: bool):
    log = iv.json_logger()
    if cached:
        with express.rules_cached(f.schema_identifier):
            iv.validate(f, log, express_rules=True)
    else:
        iv.validate(f, log, express_rules=True)
    return sorted(f"{s.get('attribute')}: {s.get('message')} {s.get('instance')}" for s in log.statements)


def test_the_cached_rules_report_exactly_what_ifcopenshells_own_run_reports(cache):
    folder, calls = cache
    f = _broken_model()
    own = _statements(f, cached=False)
    assert any("IfcDirection.MagnitudeGreaterZero" in s for s in own) and len(own) == 2  # it breaks two rules
    assert _statements(f, cached=True) == own and calls == ["IFC4"]
    (stored,) = folder.iterdir()
    assert stored.name.startswith(f"IFC4-ifcopenshell{ifcopenshell.version}-") and stored.suffix == ".marshal"
    assert getattr(rx, "ast") is express.ast and not hasattr(rx, "compile")  # the executor is left as it was


def test_a_second_process_loads_the_rules_from_the_cache_folder_without_compiling(cache, monkeypatch):
    folder, calls = cache
    express.rules_code("IFC4")
    monkeypatch.setattr(express, "_MEMO", {})  # as in a new process
    code, path = express.rules_code("IFC4")
    assert calls == ["IFC4"] and path.parent == folder and path.is_file() and code.co_filename == "IFC4.py"
    assert any("MagnitudeGreaterZero" in s for s in _statements(_broken_model(), cached=True))
    assert calls == ["IFC4"]


def test_a_damaged_cache_file_is_compiled_again_and_an_unwritable_folder_only_kept_in_memory(cache, tmp_path, monkeypatch):
    folder, calls = cache
    _, path = express.rules_code("IFC4")
    path.write_bytes(b"not marshal data")
    monkeypatch.setattr(express, "_MEMO", {})
    code, again = express.rules_code("IFC4")
    assert again == path and code.co_filename == "IFC4.py" and len(calls) == 2
    blocker = tmp_path / "file"
    blocker.write_text("a file where the folder should be")
    monkeypatch.setenv("BIMADAPT_CACHE_DIR", str(blocker))
    monkeypatch.setattr(express, "_MEMO", {})
    code, nowhere = express.rules_code("IFC4")
    assert nowhere is None and code.co_filename == "IFC4.py"
