"""Regenerate the pictures in README.md (docs/img/) from the shipped samples, with the CLI.

    .venv/bin/python scripts/make_readme_pictures.py

The report screenshot needs Debian's chromium (apt-get install chromium); without it that picture
is skipped.
"""

import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "core"))

from bimadapt.cli import main  # noqa: E402


def run(*argv):
    code = main([str(a) for a in argv])
    if code:
        raise SystemExit(f"bimadapt {' '.join(map(str, argv))} exited {code}")


if __name__ == "__main__":
    img = ROOT / "docs" / "img"
    with tempfile.TemporaryDirectory() as tmp:
        run("demo", "--out", tmp)
        (img / "expected_view.png").write_bytes((Path(tmp) / "expected_view.png").read_bytes())
        import shutil
        import subprocess

        if shutil.which("chromium"):
            subprocess.run(["chromium", "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                            "--disable-background-networking", "--disable-component-update", "--disable-sync",
                            f"--user-data-dir={tmp}/chromium", "--window-size=1300,2300",
                            f"--screenshot={img / 'report.png'}", f"file://{tmp}/report.html"],
                           check=True, capture_output=True, timeout=120)
        scan = Path(tmp) / "left_right.npz"
        run("simulate", ROOT / "ifc_samples" / "specimen_butt_joint.ifc", "--as-built", "left-right",
            "--condition", "realistic", "--seed", "1", "-o", scan)
        run("scan", "show", scan, "-o", img / "scan_left_right.png")
