"""Trajectory-level splits and the unified benchmark."""
import numpy as np
import pandas as pd
import pytest

from fixtures_datasets import make_all
from pharl_lib.config import load_config
from pharl_lib.data.benchmark import BenchmarkError, build_benchmark, load_index, load_timestamps, video_path
from pharl_lib.data.splits import assign_splits

FR = [438 / 550, 56 / 550, 56 / 550]


def paper_like(datasets=("le2i", "urfd", "caucafall", "gmdcsa24"), head=True):
    spec = {"le2i": (190, 130, 0), "urfd": (100, 60, 0), "caucafall": (100, 50, 10), "gmdcsa24": (160, 79, 4),
            "simfall": (550, 319, 0)}
    rows = []
    for ds in datasets:
        n, nf, ns = spec[ds]
        for i in range(n):
            fall = i < nf
            rows.append({"traj_id": f"{ds}-{i:03d}", "dataset": ds, "fall": fall,
                         "subject": f"S{i % ns}" if ns else "",
                         "head_contact": (bool(i % 5 == 0) if fall else False) if head else np.nan})
    return pd.DataFrame(rows)


def test_every_trajectory_one_split_and_reproducible():
    idx = paper_like()
    a = assign_splits(idx, FR, seed=0)
    b = assign_splits(idx.sample(frac=1.0, random_state=3), FR, seed=0)      # row order does not matter
    assert set(a["split"]) == {"train", "val", "test"}
    assert a["traj_id"].is_unique and len(a) == len(idx)
    assert a.set_index("traj_id")["split"].equals(b.set_index("traj_id")["split"].loc[a["traj_id"]])
    c = assign_splits(idx, FR, seed=1)
    assert not a["split"].equals(c["split"])
    assert (idx["split"] if "split" in idx else pd.Series(dtype=str)).empty    # input not modified


def test_proportions_without_subjects():
    idx = paper_like(("simfall",))
    s = assign_splits(idx, FR, seed=0)["split"].value_counts()
    assert abs(s["train"] - 438) <= 2 and abs(s["val"] - 56) <= 2 and abs(s["test"] - 56) <= 2


def test_proportions_trajectory_level_all_datasets():
    s = assign_splits(paper_like(), FR, seed=0, subject_disjoint=False)["split"].value_counts()
    assert abs(s["train"] - 438) <= 4 and abs(s["val"] - 56) <= 4 and abs(s["test"] - 56) <= 4


def test_stratified_fall_and_head_contact():
    out = assign_splits(paper_like(("simfall",)), FR, seed=0)
    for split, g in out.groupby("split"):
        frac = len(g) / len(out)
        assert abs(g["fall"].mean() - 319 / 550) < 0.04, split
        assert g["head_contact"].sum() >= 1
        assert abs(g["head_contact"].sum() / out["head_contact"].sum() - frac) < 0.04, split


def test_head_contact_missing_or_nan_is_accepted():
    idx = paper_like(("le2i",), head=False)
    out = assign_splits(idx, FR, seed=0)
    assert set(out["split"]) == {"train", "val", "test"}
    out2 = assign_splits(idx.drop(columns="head_contact"), FR, seed=0)
    assert out["split"].tolist() == out2["split"].tolist()


def test_subject_disjoint():
    out = assign_splits(paper_like(), FR, seed=0)
    known = out[out["subject"] != ""]
    per = known.groupby(["dataset", "subject"])["split"].nunique()
    assert (per == 1).all()
    cau = out[out.dataset == "caucafall"]["split"].value_counts()
    assert (cau["train"], cau["val"], cau["test"]) == (80, 10, 10)         # 10 subjects -> 8 / 1 / 1
    gm = out[out.dataset == "gmdcsa24"].groupby("split")["subject"].nunique()
    assert set(gm.index) == {"train", "val", "test"}                        # 4 subjects: 2 / 1 / 1
    assert out.attrs["split_groups"]["gmdcsa24"] == "subject"
    auto = assign_splits(paper_like(), FR, seed=0, subject_disjoint="auto")
    assert auto.attrs["split_groups"] == {"caucafall": "subject", "gmdcsa24": "trajectory", "le2i": "trajectory",
                                          "urfd": "trajectory"}


def test_stable_when_a_dataset_is_added():
    base = assign_splits(paper_like(("le2i", "caucafall")), FR, seed=0)
    more = assign_splits(paper_like(("le2i", "caucafall", "urfd")), FR, seed=0)
    m = more.set_index("traj_id")["split"]
    b = base.set_index("traj_id")["split"]
    assert m.loc[b.index].equals(b)


def test_bad_fractions():
    with pytest.raises(ValueError):
        assign_splits(paper_like(("urfd",)), [0.5, 0.5], 0)


# ------------------------------------------------------------------------------------------ benchmark
def _fake_simfall(n=12):
    return pd.DataFrame({"traj_id": [f"simfall-{i:03d}" for i in range(n)], "dataset": "simfall",
                         "subject": "", "video": [f"videos/simfall-{i:03d}.mp4" for i in range(n)], "fps": 30.0,
                         "n_frames": 120, "width": 64, "height": 48, "fall": [i % 2 == 0 for i in range(n)],
                         "fall_start": [30 if i % 2 == 0 else np.nan for i in range(n)],
                         "fall_end": [60 if i % 2 == 0 else np.nan for i in range(n)], "split": "",
                         "meta": "{}", "head_contact": [i % 4 == 0 for i in range(n)]})


def test_build_benchmark(tmp_path, artifacts, monkeypatch):
    roots = make_all(tmp_path / "data")
    for ds, r in roots.items():
        monkeypatch.setenv(f"PHARL_DATA_{ds.upper()}", str(r))
    cfg = load_config("smoke", {"data": {"datasets": ["simfall", "le2i", "urfd", "caucafall", "gmdcsa24"]}})
    sim = _fake_simfall()
    idx = build_benchmark(cfg, simfall_index=sim)
    assert set(idx["dataset"]) == {"simfall", "le2i", "urfd", "caucafall", "gmdcsa24"}
    assert set(idx["split"]) <= {"train", "val", "test"} and (idx["split"] != "").all()
    assert (idx.loc[idx.dataset == "simfall", "root"] == "simfall").all()
    assert (idx.loc[idx.dataset == "le2i", "root"] == "le2i").all()
    assert not any(str(v).startswith("/") for v in idx["video"])
    out = list((artifacts / "benchmark").iterdir())
    assert len(out) == 1
    files = {p.name for p in out[0].iterdir()}
    assert {"index.csv", "report_le2i.csv", "report_urfd.csv", "report_caucafall.csv",
            "report_gmdcsa24.csv"} <= files
    rep = pd.read_csv(out[0] / "report_le2i.csv")
    assert set(rep.columns) == {"dataset", "file", "reason", "action"} and len(rep) > 0
    again = load_index(out[0] / "index.csv")
    assert again["traj_id"].tolist() == idx["traj_id"].tolist()
    assert again["fall"].dtype == bool and again["split"].tolist() == idx["split"].tolist()
    row = again[again.dataset == "gmdcsa24"].iloc[0]
    assert video_path(row, cfg).is_file()
    cfg.data.roots["simfall"] = str(tmp_path / "sim")
    assert video_path(again[again.dataset == "simfall"].iloc[0], cfg) == tmp_path / "sim" / "videos" / "simfall-000.mp4"
    ts = load_timestamps(out[0])
    real = again[again.dataset != "simfall"]
    assert set(ts) == set(real["traj_id"])
    assert all(len(ts[t]) == n for t, n in zip(real["traj_id"], real["n_frames"]))
    assert idx.attrs["benchmark_dir"] == str(out[0])
    from pharl_lib.data.windows import make_windows
    w_auto = make_windows(idx, cfg.windows)
    w_ts = make_windows(idx, cfg.windows, timestamps=ts)
    assert w_auto.equals(w_ts) and len(w_auto) > len(idx)
    # cached: a second call reads the same index
    assert build_benchmark(cfg, simfall_index=sim)["split"].tolist() == idx["split"].tolist()


def test_build_benchmark_missing_root(artifacts, monkeypatch):
    monkeypatch.delenv("PHARL_DATA_LE2I", raising=False)
    cfg = load_config("smoke", {"data": {"datasets": ["le2i"]}})
    with pytest.raises(BenchmarkError, match="PHARL_DATA_LE2I"):
        build_benchmark(cfg)


def test_build_benchmark_real_gmdcsa(shared_data, artifacts, monkeypatch):
    monkeypatch.setenv("PHARL_DATA_GMDCSA24", str(shared_data / "gmdcsa24"))
    cfg = load_config("smoke", {"data": {"datasets": ["gmdcsa24"]}})
    idx = build_benchmark(cfg)
    assert len(idx) == 4 and (idx["root"] == "gmdcsa24").all() and (idx["split"] != "").all()
    assert all(video_path(r, cfg).is_file() for _, r in idx.iterrows())
    rep = pd.read_csv(next((artifacts / "benchmark").iterdir()) / "report_gmdcsa24.csv")
    assert (rep["reason"].str.startswith("missing video")).sum() == 156
