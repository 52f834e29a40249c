"""Bad input at the paper's size: a video where the person never appears, and a SimFall world where
some (or every) trajectory fails to generate. Neither may crash the batch; both are recorded."""
import json

import numpy as np
import pandas as pd
import pytest

from pharl_lib.config import load_config
from pharl_lib.data.clips import build_clip_cache, load_clips
from pharl_lib.data.person_box import crop_resize, window_crop_box
from pharl_lib.data.readers.common import scan_video, video_row
from pharl_lib.data.windows import make_windows
from pharl_lib.errors import PharlError
from pharl_lib.guards import EmptyStageInput
from pharl_lib.seeding import rng
from pharl_lib.simfall import generate as gen
from pharl_lib.video import read_video, write_video

from test_simfall_generate import StandIn

VW, VH, T, FPS = 128, 96, 40, 20.0


def _room(textured: bool):
    if not textured:                                             # one uniform grey frame
        return np.full((VH, VW, 3), 128, np.uint8)
    return rng(0, "room").uniform(60, 200, (VH, VW, 3)).astype(np.uint8)


def _walker():
    """The textured room with a 12x30 px 'person' walking right."""
    room = _room(True)
    out = np.repeat(room[None], T, axis=0)
    for t in range(T):
        x0 = 10 + 2 * t
        out[t, 50:80, x0:x0 + 12] = [30, 160, 40]
    return out


def _index(tmp_path):
    rows = []
    for name, frames in (("uniform", np.repeat(_room(False)[None], T, 0)),
                         ("empty-room", np.repeat(_room(True)[None], T, 0)), ("walker", _walker())):
        p = tmp_path / f"{name}.mp4"
        write_video(p, frames, FPS)
        rows.append(video_row(traj_id=name, dataset="x", subject="", video=p.name, scan=scan_video(p), fall=False))
    return pd.DataFrame(rows)


def test_a_video_without_a_person_gets_whole_frame_crops_flagged_and_counted(tmp_path):
    cfg = load_config("smoke")                                   # clips.crop = "person", as in the paper runs
    assert cfg.clips.crop == "person"
    index = _index(tmp_path)
    win = make_windows(index, cfg.windows)
    out_dir = tmp_path / "clips"
    arr = np.asarray(load_clips(build_clip_cache(win, index, cfg, out_dir, lambda r: tmp_path / r["video"])))
    st = pd.read_csv(out_dir / "clips_windows.csv", keep_default_na=False)
    assert st["clip_ok"].all()                                    # nothing failed, nothing raised
    nobody = st["traj_id"].isin(["uniform", "empty-room"]).to_numpy()
    assert nobody.sum() >= 4 and (~nobody).sum() >= 2
    # the person track found nobody: the boxes are the whole frame, every crop that frame grown by the margin
    for tid in ("uniform", "empty-room"):
        z = np.load(out_dir / "boxes" / f"{tid}.npz")
        assert not z["found"].any() and np.allclose(z["boxes"], [0, 0, VW, VH])
    crops = st[["crop_x0", "crop_y0", "crop_x1", "crop_y1"]].to_numpy(float)
    whole = window_crop_box(np.array([[0, 0, VW, VH]], float), (VW, VH), cfg.clips.width / cfg.clips.height,
                            cfg.clips.crop_margin, cfg.clips.crop_min_frac)
    assert np.allclose(crops[nobody], whole) and (whole[:2] <= 0).all() and (whole[2:] >= [VW, VH]).all()
    # ... so the clip frames hold the whole decoded frame
    frames, _ = read_video(tmp_path / "empty-room.mp4")
    i = int(np.flatnonzero(st["traj_id"] == "empty-room")[0])
    assert np.array_equal(arr[i, 0], crop_resize(frames[0], whole, (cfg.clips.width, cfg.clips.height)))
    # flagged per window, counted in clips.json, one whole_frame row per video in clips_report.csv
    assert (st.loc[nobody, "clip_flag"] == "no_person").all() and (st.loc[nobody, "person_found"] == 0).all()
    assert (st.loc[~nobody, "clip_flag"] == "").all() and (st.loc[~nobody, "person_found"] > 0.5).all()
    assert not np.allclose(crops[~nobody], [0, 0, VW, VH], atol=1.0)   # the walker keeps a person crop
    info = json.loads((out_dir / "clips.json").read_text())
    assert info["windows_without_person"] == int(nobody.sum()) and info["videos_without_person"] == 2
    assert info["n_ok"] == len(st) and info["n_failed"] == 0
    rep = pd.read_csv(out_dir / "clips_report.csv")
    assert sorted(rep["traj_id"]) == ["empty-room", "uniform"] and set(rep["action"]) == {"whole_frame"}
    assert rep["reason"].str.contains("no person found").all()


def test_full_frame_clips_gain_no_person_columns(tmp_path):
    cfg = load_config("smoke", {"clips": {"crop": "full"}})
    index = _index(tmp_path)
    build_clip_cache(make_windows(index, cfg.windows), index, cfg, tmp_path / "c", lambda r: tmp_path / r["video"])
    st = pd.read_csv(tmp_path / "c" / "clips_windows.csv")
    assert "clip_flag" not in st and "person_found" not in st
    assert "windows_without_person" not in json.loads((tmp_path / "c" / "clips.json").read_text())


# ---------------------------------------------------------------- SimFall: failing trajectories

def _cfg(seed=0):
    return load_config("smoke", overrides={"simfall": {"counts": {"urfd": [2, 1]}, "width": 48, "workers": 1,
                                                        "seed": seed}})


def _break(monkeypatch, bad: set):
    """make_trajectory raises (outside the attempts it records) for the trajectories in ``bad``."""
    orig = gen.make_trajectory

    def task(t, ctx):
        if t["traj_id"] in bad:
            raise OSError(f"disk full while writing {t['traj_id']} (injected)")
        return orig(t, ctx)
    monkeypatch.setattr(gen, "make_trajectory", task)
    return orig


def _world_files(root):
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*"))
            if p.is_file() and p.name != "timing.csv"}


def test_failing_trajectories_are_listed_and_the_world_goes_on(artifacts, monkeypatch):
    cfg = _cfg()
    root = gen.simfall_root(cfg)
    good = gen.generate_simfall(cfg, backend=StandIn(), progress=False)       # the world without failures
    assert not (root / "failures.csv").exists()
    clean = _world_files(root)
    # the same world from scratch, one trajectory's task raising: listed, the others indexed, warned once
    for p in root.rglob("*"):
        if p.is_file():
            p.unlink()
    orig = _break(monkeypatch, {"simfall-urfd-0001"})
    with pytest.warns(UserWarning) as record:
        index = gen.generate_simfall(cfg, backend=StandIn(), progress=False)
    msgs = [str(w.message) for w in record if "simfall" in str(w.message)]
    assert len(msgs) == 1 and "1 trajectories could not be generated (simfall-urfd-0001)" in msgs[0]
    assert "failures.csv" in msgs[0]
    assert index["traj_id"].tolist() == ["simfall-urfd-0000", "simfall-urfd-0002"]
    pd.testing.assert_frame_equal(index, good[good.traj_id != "simfall-urfd-0001"].reset_index(drop=True))
    fails = pd.read_csv(root / "failures.csv")
    assert fails.to_dict("records") == [{"traj_id": "simfall-urfd-0001", "attempt": -1, "action": "failed",
                                         "reason": "OSError: disk full while writing simfall-urfd-0001 (injected)"}]
    assert "simfall-urfd-0001" in set(pd.read_csv(root / "report.csv")["traj_id"])
    assert not list(root.glob("*/simfall-urfd-0001.*"))                       # no partial files left
    for tid in index["traj_id"]:                                              # the successes are intact
        assert (root / "videos" / f"{tid}.mp4").read_bytes() == clean[f"videos/{tid}.mp4"]
        assert (root / "joints" / f"{tid}.npz").read_bytes() == clean[f"joints/{tid}.npz"]
    # the cached successes survive a resume that fails again, untouched (nothing re-simulated)
    (root / "index.csv").unlink()
    backend = StandIn()
    mtimes = {p: p.stat().st_mtime_ns for p in root.glob("*/*") if p.is_file()}
    with pytest.warns(UserWarning, match="1 trajectories could not be generated"):
        again = gen.generate_simfall(cfg, backend=backend, progress=False)
    assert backend.calls == 0 and {p: p.stat().st_mtime_ns for p in mtimes} == mtimes
    pd.testing.assert_frame_equal(again, index)
    # fixed: the resumed world generates the missing one and equals the world that never failed
    monkeypatch.setattr(gen, "make_trajectory", orig)
    (root / "index.csv").unlink()
    fixed = gen.generate_simfall(cfg, backend=StandIn(), progress=False)
    pd.testing.assert_frame_equal(fixed, good)
    assert not (root / "failures.csv").exists()
    after = _world_files(root)
    assert after.keys() == clean.keys()
    for rel in clean:                                     # contacts JSON hold wall-clock timings: not compared
        if not rel.startswith("contacts/"):
            assert after[rel] == clean[rel], rel


def test_a_world_where_every_trajectory_fails_stops_naming_the_world_and_the_first_failure(artifacts, monkeypatch):
    cfg = _cfg(seed=3)
    root = gen.simfall_root(cfg)
    _break(monkeypatch, {t["traj_id"] for t in gen.plan_tasks(cfg)})
    with pytest.raises(EmptyStageInput) as err:
        gen.generate_simfall(cfg, backend=StandIn(), progress=False)
    msg = str(err.value)
    assert isinstance(err.value, PharlError) and "\n" not in msg
    assert msg.startswith("simfall: none of the 3 trajectories could be generated")
    assert f"the world {root.parent.name}/{root.name} " in msg or f"the world {root} " in msg   # its folder
    assert "(simfall.seed = 3)" in msg
    assert "first failure is simfall-urfd-0000 (OSError: disk full while writing simfall-urfd-0000 (injected))" in msg
    assert msg.endswith("report.csv")
    assert not (root / "index.csv").exists()                      # the next call tries again
    assert len(pd.read_csv(root / "failures.csv")) == 3
    # the benchmark stage (load_simfall_index) stops with the same one-line error
    with pytest.raises(EmptyStageInput, match="first failure is simfall-urfd-0000"):
        gen.load_simfall_index(cfg, backend=StandIn(), progress=False)
