"""Windows on each video's clock, VFR resampling, and the clip cache against a plain per-window decode."""
import json

import numpy as np
import pandas as pd
import pytest

from fixtures_datasets import corrupt, video
from pharl_lib.config import load_config
from pharl_lib.data import clips as clips_mod
from pharl_lib.data.clips import build_clip_cache, load_clips
from pharl_lib.data.readers.common import scan_video, video_row
from pharl_lib.video import read_video
from pharl_lib.data.windows import WINDOW_COLUMNS, make_windows, n_clip_frames, window_frame_indices


def _row(traj, n, fps, duration=None, fall=False):
    meta = {} if duration is None else {"duration_s": duration}
    return {"traj_id": traj, "dataset": "x", "subject": "", "video": f"{traj}.mp4", "fps": fps, "n_frames": n,
            "width": 32, "height": 24, "fall": fall, "fall_start": 30 if fall else np.nan,
            "fall_end": 40 if fall else np.nan, "split": "train", "meta": json.dumps(meta)}


def test_window_counts_and_bounds():
    cfg = load_config("cpu", {"windows": {"fps": 8.0}})   # length 1 s, stride 0.5 s, 8 fps
    idx = pd.DataFrame([_row("a", 100, 25.0, fall=True), _row("b", 15, 25.0), _row("c", 91, 30.0, duration=3.0333)])
    w = make_windows(idx, cfg.windows)
    assert list(w.columns[:len(WINDOW_COLUMNS)]) == WINDOW_COLUMNS
    assert (w.groupby("traj_id").size() == pd.Series({"a": 7, "b": 1, "c": 5})).all()
    a = w[w.traj_id == "a"]
    assert a["t0"].tolist() == [0, 13, 25, 38, 50, 63, 75]
    assert ((a["t1"] - a["t0"]).between(24, 26)).all()
    assert (w["t0"] >= 0).all() and (w["t1"] <= w["traj_id"].map(idx.set_index("traj_id")["n_frames"])).all()
    assert (w["t0"] < w["t1"]).all() and (w["end_s"] - w["start_s"] == 1.0).all()
    assert w["window_id"].is_unique and (w["split"] == "train").all()
    assert a["in_fall"].tolist() == [False, True, True, True, False, False, False]   # fall [30, 40)
    assert w[w.traj_id == "b"].iloc[0][["t0", "t1"]].tolist() == [0, 15]     # shorter than one window
    assert n_clip_frames(cfg.windows) == 8


def _vfr_timestamps():
    # 2 s at 30 fps, 2 s at 15 fps, then 1 s at 30 fps with jitter (like GMDCSA-24's night/day clips)
    t = list(np.arange(60) / 30) + list(2 + np.arange(30) / 15) + list(4 + np.arange(30) / 30 + 0.004)
    return np.asarray(t) + 0.5                         # a non-zero first timestamp


def test_vfr_frame_indices_nearest_by_timestamp():
    cfg = load_config("cpu", {"windows": {"fps": 8.0}})
    ts = _vfr_timestamps()
    idx = pd.DataFrame([_row("v", len(ts), 24.0)])
    w = make_windows(idx, cfg.windows, timestamps={"v": ts})
    rel = ts - ts[0]
    assert len(w) == int((rel[-1] + np.median(np.diff(rel)) - 1.0) // 0.5) + 1
    for _, r in w.iterrows():
        assert rel[r.t0] >= r.start_s - 1e-9 and (r.t0 == 0 or rel[r.t0 - 1] < r.start_s)
        got = window_frame_indices(r, ts, cfg.windows)
        t = r.start_s + np.arange(8) / 8.0
        ref = np.array([int(np.argmin(np.abs(rel - x))) for x in t])     # argmin: ties to the earlier frame
        assert np.array_equal(got, ref)
        assert got.shape == (8,) and np.all(np.diff(got) >= 0)
    # in the 15 fps stretch samples land on every other 30-fps-rate slot: spacing follows the clock
    r = w[w.start_s == 2.0].iloc[0]
    got = window_frame_indices(r, ts, cfg.windows)
    assert np.allclose(rel[got], r.start_s + np.arange(8) / 8.0, atol=1 / 30 + 1e-9)


def _videos(tmp_path):
    specs = [("v25", 40, 25.0, 0), ("v30", 47, 30.0, 1), ("v20", 23, 20.0, 2)]
    rows = []
    for name, n, fps, seed in specs:
        p = video(tmp_path / f"{name}.avi", n, fps, seed=seed)
        rows.append(video_row(traj_id=name, dataset="x", subject="", video=p.name, scan=scan_video(p),
                              fall=seed == 1))
    corrupt(tmp_path / "bad.avi")
    bad = dict(rows[0])
    bad.update(traj_id="bad", video="bad.avi")
    rows.append(bad)
    return pd.DataFrame(rows)


def _reference(windows, index, root, cfg):
    F, W, H = n_clip_frames(cfg.windows), cfg.clips.width, cfg.clips.height
    out = np.zeros((len(windows), F, H, W, 3), np.uint8)
    by = index.set_index("traj_id")
    for i, r in windows.iterrows():
        try:
            frames, ts = read_video(root / by.loc[r.traj_id, "video"], size=(W, H))
        except Exception:
            continue
        out[i] = frames[window_frame_indices(r, ts, cfg.windows)]
    return out


def test_clip_cache_equals_reference_and_flags_bad(tmp_path):
    cfg = load_config("smoke", {"windows": {"fps": 8.0}, "clips": {"width": 16, "height": 12, "crop": "full"}})
    index = _videos(tmp_path)
    windows = make_windows(index, cfg.windows)
    out = build_clip_cache(windows, index, cfg, tmp_path / "cache", lambda r: tmp_path / r["video"])
    arr = load_clips(out)
    assert arr.shape == (len(windows), 8, 12, 16, 3) and arr.dtype == np.uint8
    ref = _reference(windows, index, tmp_path, cfg)
    assert np.array_equal(np.asarray(arr), ref)
    st = pd.read_csv(tmp_path / "cache" / "clips_windows.csv")
    assert st["window_id"].tolist() == windows["window_id"].tolist()
    assert (st["clip_ok"] == (st["traj_id"] != "bad")).all()
    assert not np.asarray(arr)[(st["traj_id"] == "bad").to_numpy()].any()
    rep = pd.read_csv(tmp_path / "cache" / "clips_report.csv")
    assert rep["traj_id"].tolist() == ["bad"] and "unreadable" in rep["reason"][0]
    assert not list((tmp_path / "cache").glob(".clips*"))              # partial files gone
    # second call: cached, nothing decoded
    calls = []
    orig = clips_mod.fill_video_clips
    clips_mod.fill_video_clips = lambda *a, **k: calls.append(1) or orig(*a, **k)
    try:
        build_clip_cache(windows, index, cfg, tmp_path / "cache", lambda r: tmp_path / r["video"])
    finally:
        clips_mod.fill_video_clips = orig
    assert not calls


def test_clip_cache_resumes_after_interrupt(tmp_path, monkeypatch):
    cfg = load_config("smoke", {"windows": {"fps": 8.0}, "clips": {"width": 16, "height": 12, "crop": "full"}})
    index = _videos(tmp_path).iloc[:3]
    windows = make_windows(index, cfg.windows)
    monkeypatch.setattr(clips_mod, "CHECKPOINT_S", 0.0)              # checkpoint after every video
    orig = clips_mod.fill_video_clips
    seen = []

    def flaky(out, rows, *a, **k):
        seen.append(int(rows[0]))
        if len(seen) == 2:
            raise KeyboardInterrupt
        return orig(out, rows, *a, **k)
    monkeypatch.setattr(clips_mod, "fill_video_clips", flaky)
    with pytest.raises(KeyboardInterrupt):
        build_clip_cache(windows, index, cfg, tmp_path / "c", lambda r: tmp_path / r["video"])
    assert not (tmp_path / "c" / "clips.npy").exists()
    seen.clear()
    monkeypatch.setattr(clips_mod, "fill_video_clips",
                        lambda out, rows, *a, **k: seen.append(1) or orig(out, rows, *a, **k))
    out = build_clip_cache(windows, index, cfg, tmp_path / "c", lambda r: tmp_path / r["video"])
    assert len(seen) == 2                                             # the finished first video is not redone
    assert np.array_equal(np.asarray(load_clips(out)), _reference(windows, index, tmp_path, cfg))


def test_clip_cache_real_vfr_clip(shared_data, tmp_path):
    cfg = load_config("smoke", {"windows": {"fps": 8.0}, "clips": {"width": 16, "height": 12, "crop": "full"}})
    root = shared_data / "gmdcsa24"
    rel = "Subject 2/ADL/23.mp4"                                       # night clip, ~15 fps, VFR
    scan = scan_video(root / rel)
    index = pd.DataFrame([video_row(traj_id="g", dataset="gmdcsa24", subject="S2", video=rel, scan=scan,
                                    fall=False)])
    windows = make_windows(index, cfg.windows, timestamps={"g": scan.timestamps})
    assert len(windows) == 13
    out = build_clip_cache(windows, index, cfg, tmp_path / "c", lambda r: root / r["video"])
    assert np.array_equal(np.asarray(load_clips(out)), _reference(windows, index, root, cfg))



def test_the_clip_status_carries_no_labels(tmp_path):
    """The clips key hashes no labelling setting, so the status file keeps the windows' identity and clip
    status, not their labels: a cache built under other labels would otherwise hold stale ones."""
    from pharl_lib.outcomes import LABEL_MODES

    cfg = load_config("smoke", {"windows": {"fps": 8.0}, "clips": {"width": 16, "height": 12, "crop": "full"}})
    index = _videos(tmp_path)
    windows = make_windows(index, cfg.windows)
    for m in LABEL_MODES:
        windows[m], windows[f"gt_{m}"] = 1, 2
    windows["label_flag"] = ""
    build_clip_cache(windows, index, cfg, tmp_path / "cache", lambda r: tmp_path / r["video"])
    st = pd.read_csv(tmp_path / "cache" / "clips_windows.csv")
    assert not {c for c in st.columns if c in LABEL_MODES or c.startswith("gt_") or c == "label_flag"}
    assert st["window_id"].tolist() == windows["window_id"].tolist() and "clip_ok" in st
