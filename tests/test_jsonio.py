"""bimadapt.jsonio.read_json: every fault of a JSON file becomes the caller's error, naming the file."""

import pytest

from bimadapt.errors import ScanFileError
from bimadapt.jsonio import read_json

KW = dict(missing="{path}: gone", unreadable="{path}: bad ({exc})", not_object="{path}: not an object")


def test_reads_a_value(tmp_path):
    p = tmp_path / "a.json"
    p.write_text('{"x": [1, 2.5, "é"]}', encoding="utf-8")
    assert read_json(p, ScanFileError, **KW) == {"x": [1, 2.5, "é"]}
    p.write_text("[1]")
    assert read_json(p, ScanFileError) == [1]  # an object is required only when not_object is given


@pytest.mark.parametrize("content, said", [
    (None, "gone"),                      # no file
    ("folder", "gone"),                  # a folder where the file should be
    (b"\xff\xfe{}", "bad (" ),           # not UTF-8
    (b'{"x": ', "bad ("),                # not JSON
    (b"[" * 100_000, "bad ("),           # deeper than the parser's stack
    (b"[1, 2]", "not an object"),
])
def test_every_fault_is_the_callers_error(tmp_path, content, said):
    p = tmp_path / "{odd} name.json"     # braces in a path are not template fields
    if content == "folder":
        p.mkdir()
    elif content is not None:
        p.write_bytes(content)
    with pytest.raises(ScanFileError) as e:
        read_json(p, ScanFileError, **KW)
    msg = str(e.value)
    assert msg.startswith(f"{p}: {said}") and "\n" not in msg
