"""The bimadapt_rhino wheel: built with the venv's setuptools, pure Python 3.9, importable bare."""

import ast
import email
import importlib.util
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    spec = importlib.util.spec_from_file_location("build_rhino_wheel", ROOT / "scripts" / "build_rhino_wheel.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.build_wheel(tmp_path_factory.mktemp("dist"))


def test_the_wheel_holds_the_package_the_client_the_command_and_the_components(wheel):
    assert wheel.name.startswith("bimadapt_rhino-") and wheel.name.endswith("-py3-none-any.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    for n in ("bimadapt_client.py", "bimadapt_rhino/__init__.py", "bimadapt_rhino/convert.py", "bimadapt_rhino/layers.py",
              "bimadapt_rhino/components.py", "bimadapt_rhino/fill_joint.py", "bimadapt_rhino/settings.py",
              "bimadapt_rhino/host/doc.py", "bimadapt_rhino/host/ui.py", "bimadapt_rhino/commands/BimAdaptFillJoint.py",
              "bimadapt_rhino/toolbar/BimAdaptFillJoint.macro"):
        assert n in names, n
    for comp in ("BA_LoadModel", "BA_JointPreview", "BA_SimulateScan", "BA_Adapt", "BA_ExportKRL"):
        assert {f"bimadapt_rhino/gh_components/{comp}/code.py", f"bimadapt_rhino/gh_components/{comp}/metadata.json"} <= names
    assert not any("__pycache__" in n or n.endswith(".pyc") for n in names)
    # the client inside is the shared one, byte for byte
    assert zipfile.ZipFile(wheel).read("bimadapt_client.py") == (ROOT / "plugin" / "client" / "bimadapt_client.py").read_bytes()


def test_the_wheel_declares_python_3_9_and_no_dependencies(wheel):
    z = zipfile.ZipFile(wheel)
    (meta_name,) = [n for n in z.namelist() if n.endswith(".dist-info/METADATA")]
    meta = email.message_from_bytes(z.read(meta_name))
    assert meta["Requires-Python"] == ">=3.9" and meta.get_all("Requires-Dist") is None


def test_every_python_file_in_the_wheel_parses_as_python_3_9(wheel):
    z = zipfile.ZipFile(wheel)
    for n in z.namelist():
        if n.endswith(".py"):
            ast.parse(z.read(n).decode("utf-8"), filename=n, feature_version=(3, 9))


def test_the_wheel_imports_in_a_bare_interpreter_without_third_party_packages(wheel):
    code = (
        "import sys; sys.path.insert(0, %r)\n"
        "import bimadapt_rhino, bimadapt_client, bimadapt_rhino.components, bimadapt_rhino.settings, "
        "bimadapt_rhino.fill_joint, bimadapt_rhino.layers\n"
        "assert bimadapt_rhino.__file__.startswith(%r), bimadapt_rhino.__file__\n"
        "assert not any(m in sys.modules for m in ('numpy', 'rhino3dm', 'bimadapt'))\n"
        "assert callable(bimadapt_rhino.components.guarded)\n"
        "try:\n    import bimadapt_rhino.convert\nexcept ImportError as e:\n    print('convert:', e)\n"
        "print(bimadapt_rhino.__version__)\n" % (str(wheel), str(wheel)))
    r = subprocess.run([sys.executable, "-I", "-S", "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    out = r.stdout.splitlines()
    # without Rhino and rhino3dm the converter says what it needs instead of failing obscurely
    assert out[0].startswith("convert:") and "rhino3dm" in out[0]
    assert out[-1] == "0.1.0"


def test_building_without_the_client_names_the_missing_file(tmp_path):
    spec = importlib.util.spec_from_file_location("build_rhino_wheel", ROOT / "scripts" / "build_rhino_wheel.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    with pytest.raises(SystemExit, match="bimadapt_client.py: the host-protocol client is missing"):
        mod.build_wheel(tmp_path / "dist", client=tmp_path / "bimadapt_client.py")
