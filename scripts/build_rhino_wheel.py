"""Build the bimadapt_rhino wheel for Rhino 8 into dist/ (make rhino-wheel).

Rhino 8's Python is CPython 3.9 and cannot hold the core (Python 3.11, numpy, open3d, ifcopenshell);
it gets a pure-Python, dependency-free wheel instead: the package plugin/rhino/bimadapt_rhino, the
host-protocol client plugin/client/bimadapt_client.py (copied in as the top-level module
``bimadapt_client``) and, as package data, the command script, the Grasshopper components and the
toolbar macro (bimadapt_rhino/commands, gh_components, toolbar). The pieces are assembled in a temporary folder and built with
``python -m pip wheel --no-deps --no-build-isolation`` using this venv's setuptools and wheel (no
download). The core stays in its venv; Rhino finds it through BIMADAPT_PYTHON or the settings file
(docs/rhino.md).

Usage::

    .venv/bin/python scripts/build_rhino_wheel.py [--out dist]
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RHINO = ROOT / "plugin" / "rhino"
CLIENT = ROOT / "plugin" / "client" / "bimadapt_client.py"
DATA = {"commands": "commands", "components": "gh_components", "toolbar": "toolbar"}
"""plugin/rhino folder -> its place inside the package (gh_components: not to shadow components.py)."""
SKIP = shutil.ignore_patterns("__pycache__", "*.pyc")


def assemble(folder: Path, client: Path = CLIENT) -> Path:
    """Lay out the wheel's source tree in ``folder`` (created); returns it."""
    if not client.is_file():
        raise SystemExit(f"{client}: the host-protocol client is missing; it goes into the wheel as bimadapt_client")
    folder.mkdir(parents=True, exist_ok=True)
    shutil.copy2(RHINO / "pyproject.toml", folder / "pyproject.toml")
    shutil.copytree(RHINO / "bimadapt_rhino", folder / "bimadapt_rhino", ignore=SKIP)
    for src, dst in DATA.items():
        shutil.copytree(RHINO / src, folder / "bimadapt_rhino" / dst, ignore=SKIP)
    shutil.copy2(client, folder / "bimadapt_client.py")
    return folder


def build_wheel(out_dir: Path = ROOT / "dist", python: str = sys.executable, client: Path = CLIENT) -> Path:
    """Build the wheel into ``out_dir`` with ``python``'s pip, setuptools and wheel; returns its path."""
    check = subprocess.run([python, "-c", "import setuptools, wheel"], capture_output=True, text=True)
    if check.returncode != 0:
        raise SystemExit(f"{python}: needs setuptools and wheel to build the Rhino wheel without downloads "
                         f"({check.stderr.strip().splitlines()[-1] if check.stderr.strip() else 'import failed'})")
    out_dir = Path(out_dir).resolve()
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="bimadapt-rhino-wheel-") as tmp:
        src = assemble(Path(tmp) / "src", client)
        before = set(out_dir.glob("bimadapt_rhino-*.whl"))
        r = subprocess.run([python, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "--disable-pip-version-check",
                            "-q", "-w", str(out_dir), str(src)], capture_output=True, text=True, cwd=tmp)
        if r.returncode != 0:
            raise SystemExit(f"pip wheel failed:\n{r.stdout}\n{r.stderr}")
    built = sorted(set(out_dir.glob("bimadapt_rhino-*.whl")) - before) or sorted(out_dir.glob("bimadapt_rhino-*.whl"))
    return max(built, key=lambda p: p.stat().st_mtime)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=ROOT / "dist", help="folder for the wheel (default dist/)")
    a = p.parse_args(argv)
    print(build_wheel(a.out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
