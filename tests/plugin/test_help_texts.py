"""The plugins' help texts say what the core does by default (its defaults live in bimadapt.defaults)."""

from pathlib import Path

import pytest

from bimadapt.defaults import AS_BUILT_CHOICES, as_built_default_text

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("path", ["plugin/rhino/components/BA_SimulateScan/metadata.json",
                                  "plugin/rhino/bimadapt_rhino/components.py",
                                  "plugin/blender/bimadapt_blender/__init__.py",
                                  "plugin/client/bimadapt_client.py"])
def test_the_as_built_help_names_the_cores_default(path):
    text = " ".join((ROOT / path).read_text(encoding="utf-8").split())
    assert as_built_default_text() in text, f"{path}: the as-built help does not say '{as_built_default_text()}'"


def test_the_blender_panel_leaves_the_as_built_to_the_core():
    """A name of its own in the panel would be a second default (and exit 2 on a joint it does not fit)."""
    text = (ROOT / "plugin/blender/bimadapt_blender/__init__.py").read_text(encoding="utf-8")
    line = next(ln for ln in text.splitlines() if "as_built: StringProperty" in ln)
    assert 'default=""' in line and not any(f'default="{n}"' in line for n in AS_BUILT_CHOICES)
