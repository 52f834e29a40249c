"""Shared fixtures: an isolated artifacts folder, the optional real data beside the project, and a
method registry that methods registered by a test do not outlive."""
import os
from contextlib import contextmanager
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


@contextmanager
def restored_methods():
    """The method registry (``learning.train.METHODS``), put back as it was on exit."""
    from pharl_lib.learning.train import METHODS

    saved = dict(METHODS)
    try:
        yield METHODS
    finally:
        METHODS.clear()
        METHODS.update(saved)


@pytest.fixture
def method_registry():
    """For tests that call ``register_method``: their methods are removed after the test."""
    with restored_methods() as methods:
        yield methods


@pytest.fixture
def restore_torch_globals():
    """train_run calls seeding.seed_torch (threads, deterministic mode); undo it for the other tests."""
    import torch

    threads, det = torch.get_num_threads(), torch.are_deterministic_algorithms_enabled()
    rng_state = torch.get_rng_state()
    yield
    torch.set_num_threads(threads)
    torch.use_deterministic_algorithms(det)
    torch.set_rng_state(rng_state)
