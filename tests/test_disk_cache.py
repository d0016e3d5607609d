"""Where the cache of derived data lives: $BIMADAPT_CACHE_DIR, else $XDG_CACHE_HOME/bimadapt, else ~/.cache/bimadapt."""

from pathlib import Path

from bimadapt.disk_cache import cache_dir


def test_the_cache_folder_follows_bimadapt_cache_dir_then_xdg_cache_home_then_home(monkeypatch, tmp_path):
    monkeypatch.setenv("BIMADAPT_CACHE_DIR", str(tmp_path / "own"))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache_dir("express") == tmp_path / "own" / "express"
    monkeypatch.delenv("BIMADAPT_CACHE_DIR")
    assert cache_dir("express") == tmp_path / "xdg" / "bimadapt" / "express"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert cache_dir("boxes") == Path(tmp_path / "home" / ".cache" / "bimadapt" / "boxes")


def test_the_tests_cache_is_a_temporary_folder():
    """tests/conftest.py points the cache at a temporary folder for the session (and its subprocesses)."""
    import os
    import tempfile

    assert Path(os.environ["BIMADAPT_CACHE_DIR"]).resolve().is_relative_to(Path(tempfile.gettempdir()).resolve())
