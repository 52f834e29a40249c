"""Shared fixtures: an isolated artifacts folder, and the optional real data beside the project."""
import os
from pathlib import Path

import pytest

import pharl_lib  # noqa: F401  (sets MUJOCO_GL before mujoco is imported)

SHARED_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"


@pytest.fixture
def artifacts(tmp_path, monkeypatch):
    """A fresh artifacts root for one test."""
    monkeypatch.setenv("PHARL_ARTIFACTS", str(tmp_path / "artifacts"))
    monkeypatch.setenv("PHARL_FIGURES", str(tmp_path / "figures"))
    return tmp_path / "artifacts"


@pytest.fixture
def shared_data():
    """Real files from the public datasets; the test is skipped when they are not beside the project."""
    if not SHARED_DATA.is_dir():
        pytest.skip(f"real data folder not present ({SHARED_DATA.name}/ beside the project)")
    return SHARED_DATA
