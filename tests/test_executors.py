"""Executors: a Dask LocalCluster labels byte for byte like local processes, a lost worker loses nothing
and its job is redone, bad executor strings and unreachable schedulers are reported with their address."""
import json
import logging
import os
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import pharl_lib  # noqa: F401
from pharl_lib import executors as E
from pharl_lib import pipeline
from pharl_lib.__main__ import main
from pharl_lib.config import load_config
from pharl_lib.data.windows import make_windows
from pharl_lib.motion import save_motion
from pharl_lib.physics.labels import window_labels
from synthetic_fall import synthetic_fall

from _pool_jobs import die_once

distributed = pytest.importorskip("distributed")
import cloudpickle  # noqa: E402

cloudpickle.register_pickle_by_value(sys.modules[__name__])   # Dask workers run this file's job wrapper

TRAJ = [("ext-000", "backward", True), ("ext-001", "forward", True), ("ext-002", "left", True),
        ("ext-003", "backward", False)]


@pytest.fixture(scope="module")
def cluster():
    c = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                                 silence_logs=logging.ERROR)
    yield c
    try:   # on a starved machine the workers' shutdown can outlast Dask's default close timeout
        c.close(timeout=120)
    except TimeoutError:
        pass


@pytest.fixture(scope="module")
def motion_root(tmp_path_factory):
    """External motion files (docs/design.md §6) of short synthetic falls and one non-fall, and their index."""
    root = tmp_path_factory.mktemp("motion")
    rows = []
    for k, (tid, direction, fall) in enumerate(TRAJ):
        s = synthetic_fall(duration_s=2.5, direction=direction, seed=k, fall=fall, fps=15.0)
        j = s["joints"].astype(np.float32)
        save_motion(root / f"{tid}.npz", j, np.ones(j.shape[:2], np.float32), s["fps"], "external:test")
        rows.append({"traj_id": tid, "dataset": "le2i", "subject": "", "video": "", "fps": s["fps"],
                     "n_frames": len(j), "fall": fall, "fall_start": None, "fall_end": None, "split": "train",
                     "meta": ""})
    return root, pd.DataFrame(rows)


def _contacts(cfg, index, monkeypatch, art: Path):
    monkeypatch.setenv("PHARL_ARTIFACTS", str(art))
    win = make_windows(index, cfg.windows)
    out = pipeline.contacts(cfg, index, win, progress=False)
    lab = window_labels(win, pipeline.read_contacts(out, win.traj_id.unique()), dict(zip(index.traj_id, index.fall)))
    return out, lab.to_csv(index=False).encode()


TIMING = ("cpu_s", "sim_wall_s")   # how long the job took: differs between any two runs, local ones too


def _files(folder: Path) -> dict:
    """Every contacts file as bytes, with the two timing fields of its meta blanked in place (a regex on
    the raw text, so everything else, records included, is compared byte for byte)."""
    import re

    pat = re.compile(rb'"(%s)": [0-9.e+-]+' % b"|".join(k.encode() for k in TIMING))
    return {p.name: pat.sub(rb'"\1": 0', p.read_bytes()) for p in sorted(folder.glob("*.json"))}


def _dying_contacts_job(args):
    """Kills its worker process the first time it sees trajectory ext-001 (a worker lost mid-job)."""
    from pharl_lib.pipeline.stages import contacts_job as real   # the worker's own, unpatched module

    tid, dst = args[0], Path(args[-1])
    marker = dst.parent.parent / "killed-once"
    if tid == "ext-001" and not marker.exists():
        marker.write_text("x")
        os._exit(1)
    return real(args)


def test_parse_executor():
    assert E.parse_executor(None) == ("local", None)
    assert E.parse_executor("local") == ("local", None)
    assert E.parse_executor("dask://sched.lab:8786") == ("dask", "tcp://sched.lab:8786")
    for bad in ("dask://nohost", "dask://h:0", "dask://h:99999", "ray://h:1", "tcp://h:1"):
        with pytest.raises(E.ExecutorError, match="dask://HOST:PORT"):
            E.parse_executor(bad)


def test_local_cluster_labels_byte_identical_and_lost_worker_redone(cluster, motion_root, tmp_path, monkeypatch):
    root, index = motion_root
    monkeypatch.setenv("PHARL_MOTION_LE2I", str(root))
    local = load_config("smoke", {"physics": {"workers": 1}})   # the local path, in this process
    out_l, lab_l = _contacts(local, index, monkeypatch, tmp_path / "local")
    assert len(_files(out_l)) == len(TRAJ)
    assert all(json.loads(v)["records"] for k, v in _files(out_l).items() if k != "ext-003.json")  # falls hit

    host_port = cluster.scheduler_address.replace("tcp://", "")
    dask_cfg = load_config("smoke", {"physics": {"workers": 2, "executor": f"dask://{host_port}"}})
    out_d, lab_d = _contacts(dask_cfg, index, monkeypatch, tmp_path / "dask")
    assert out_d.name == out_l.name                      # the executor is not part of the stage key
    assert _files(out_d) == _files(out_l) and lab_d == lab_l

    # a worker dies in the middle of a job: the finished files stay, the job is redone, same bytes
    monkeypatch.setattr(pipeline.stages, "contacts_job", _dying_contacts_job)
    out_k, lab_k = _contacts(dask_cfg, index, monkeypatch, tmp_path / "killed")
    assert (out_k.parent / "killed-once").exists()
    assert _files(out_k) == _files(out_l) and lab_k == lab_l
    assert not list(out_k.glob(".*.tmp"))                 # nothing half-written left behind
    assert pd.read_csv(out_k / "report.csv").empty


def test_run_jobs_returns_job_errors_and_keeps_order_free(cluster):
    spec = "dask://" + cluster.scheduler_address.replace("tcp://", "")
    got = {i: (r, e) for i, r, e in E.run_jobs(_square_or_fail, [1, 2, -1, 4], spec)}
    assert {i: r for i, (r, e) in got.items() if e is None} == {0: 1, 1: 4, 3: 16}
    assert isinstance(got[2][1], ValueError)


def _square_or_fail(x):
    if x < 0:
        raise ValueError(f"negative {x}")
    return x * x


def test_unreachable_scheduler_is_named(capsys, monkeypatch):
    import socket

    with socket.socket() as s:   # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with pytest.raises(E.ExecutorError, match=f"tcp://127.0.0.1:{port} is unreachable"):
        with E.open_executor(f"dask://127.0.0.1:{port}", timeout_s=1):
            pass
    monkeypatch.setenv("PHARL_DASK_TIMEOUT_S", "1")
    assert main(["contacts", "--profile", "smoke", "--executor", f"dask://127.0.0.1:{port}"]) == 2
    assert f"tcp://127.0.0.1:{port} is unreachable" in capsys.readouterr().err
    assert main(["contacts", "--profile", "smoke", "--executor", "dask:/oops"]) == 2
    assert "not 'local' or 'dask://HOST:PORT'" in capsys.readouterr().err



def test_local_pool_redoes_the_jobs_of_a_dead_worker(tmp_path):
    jobs = [str(tmp_path / n) for n in ("a", "b", "c")]
    got = sorted((i, r, e) for i, r, e in E.run_jobs(die_once, jobs, "local", workers=2))
    assert got == [(0, "a", None), (1, "b", None), (2, "c", None)]
    assert (tmp_path / "b").exists()                      # the worker did die once
    # with no retries left the lost job is reported, not hidden
    (tmp_path / "b").unlink()
    got = {i: e for i, _, e in E.run_jobs(die_once, jobs, "local", workers=2, retries=0)}
    assert type(got[1]).__name__ == "BrokenProcessPool"
