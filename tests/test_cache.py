"""The cache folder follows AEROASSIST_CACHE at each use, and each test session has its own."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from aeroassist.solvers.fast import CACHE_DIR


def test_cache_dir_is_read_at_use_not_at_import(monkeypatch, tmp_path):
    monkeypatch.setenv("AEROASSIST_CACHE", str(tmp_path / "a"))
    assert CACHE_DIR / "x.so" == tmp_path / "a" / "x.so"
    CACHE_DIR.mkdir(parents=True, exist_ok=True)
    assert (tmp_path / "a").is_dir()
    monkeypatch.setenv("AEROASSIST_CACHE", str(tmp_path / "b"))
    assert os.fspath(CACHE_DIR) == str(tmp_path / "b")
    monkeypatch.delenv("AEROASSIST_CACHE")
    assert CACHE_DIR / "x" == Path(tempfile.gettempdir()) / "aeroassist-cache" / "x"


def test_the_session_cache_is_fresh_and_private(tmp_path_factory):
    """conftest's session fixture: a folder of this session's own, not a shared cache."""
    here = Path(os.environ["AEROASSIST_CACHE"])
    assert here != Path(tempfile.gettempdir()) / "aeroassist-cache"
    assert tmp_path_factory.getbasetemp() in here.parents
