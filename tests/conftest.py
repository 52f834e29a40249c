"""Shared fixtures: an isolated artifacts folder, the optional real data beside the project, torch's
global state put back after a training test, and one real smoke-profile training run per session."""
import os
from contextlib import contextmanager
from pathlib import Path
from types import SimpleNamespace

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
def torch_globals_restored():
    """Torch's thread count, deterministic mode (and its NaN fill) and RNG state, put back as they were on exit."""
    import torch

    threads, det = torch.get_num_threads(), torch.are_deterministic_algorithms_enabled()
    rng_state, fill = torch.get_rng_state(), torch.utils.deterministic.fill_uninitialized_memory
    try:
        yield
    finally:
        torch.set_num_threads(threads)
        torch.use_deterministic_algorithms(det)
        torch.set_rng_state(rng_state)
        torch.utils.deterministic.fill_uninitialized_memory = fill


@pytest.fixture
def restore_torch_globals():
    """train_run calls seeding.seed_torch (threads, deterministic mode); undo it for the other tests."""
    with torch_globals_restored():
        yield


@pytest.fixture(scope="session")
def smoke_run_session(tmp_path_factory):
    """One real ``python -m pharl_lib train --profile smoke --method pharl --seed 0`` (about 30 s), made
    once per session in its own artifacts folder; use :func:`smoke_run`, which points PHARL_ARTIFACTS at it.

    ``artifacts``, ``run_dir``, ``eval_dir`` (its evaluation under the smoke settings), ``metrics``
    (that evaluation's ``metrics.json``), ``cfg``. Tests that change the run work on a copy of it."""
    from pharl_lib import paths, pipeline
    from pharl_lib.__main__ import main
    from pharl_lib.config import load_config

    art = tmp_path_factory.mktemp("smoke_run") / "artifacts"
    with pytest.MonkeyPatch.context() as mp, torch_globals_restored():
        mp.setenv("PHARL_ARTIFACTS", str(art))
        mp.delenv("PHARL_PROFILE", raising=False)
        assert main(["train", "--profile", "smoke", "--method", "pharl", "--seed", "0"]) == 0
        cfg = load_config("smoke")
        edir = pipeline.eval_dir(cfg, "pharl", 0)
        return SimpleNamespace(artifacts=art, run_dir=pipeline.run_dir(cfg, "pharl", 0), eval_dir=edir,
                               metrics=paths.read_json(edir / "metrics.json"), cfg=cfg)


@pytest.fixture
def smoke_run(smoke_run_session, monkeypatch):
    """The session's smoke run (:func:`smoke_run_session`), with PHARL_ARTIFACTS pointed at its artifacts."""
    monkeypatch.setenv("PHARL_ARTIFACTS", str(smoke_run_session.artifacts))
    monkeypatch.delenv("PHARL_PROFILE", raising=False)
    return smoke_run_session
