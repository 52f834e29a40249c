"""``python -m pharl_lib embed`` on a run folder the real ``train`` wrote (the session's smoke run,
tests/conftest.py): its evaluation's axis, the clips the evaluation embedded, a report line for every
video it cannot score, and errors that say what to run."""
import shlex
import shutil

import numpy as np
import pandas as pd
import pytest

from pharl_lib import paths, pipeline
from pharl_lib.__main__ import main
from pharl_lib.config import load_config
from pharl_lib.data.benchmark import video_path
from pharl_lib.embed import EmbedError, embed_video, load_run
from pharl_lib.video import write_video
from roundoff import encoder_rho


def emb_cols(t):
    return [c for c in t.columns if c.startswith("e") and c[1:].isdigit()]


def person_video(path, n=40, fps=10.0, step=1):
    """A static room and a dark block that walks across it (what background subtraction finds)."""
    frames = np.full((n, 48, 64, 3), 200, np.uint8)
    for k in range(n):
        x = 4 + k * step
        frames[k, 14:40, x:x + 10] = 30
    write_video(path, frames, fps)


def copy_run(smoke_run, tmp_path):
    dst = tmp_path / "run"
    shutil.copytree(smoke_run.run_dir, dst)
    return dst


def one_error_line(capsys) -> str:
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    return lines[0]


def test_embed_of_a_training_world_video_equals_the_evaluations_embeddings(smoke_run):
    """Same windows, person crops and encoder as the evaluation: the stored embeddings, to the float32
    round-off of batching the windows another way (one video's windows here, the world's in the evaluation)."""
    cfg = smoke_run.cfg
    index = pipeline.benchmark(cfg, progress=False)
    lab = pipeline.labels(cfg, index, progress=False)
    stored = np.load(smoke_run.eval_dir / "embeddings_best.npy")
    run = load_run(smoke_run.run_dir)
    assert run["eval_key"] == smoke_run.eval_dir.name
    axis = np.asarray(smoke_run.metrics["best"]["union"]["test"]["axis"])
    assert np.allclose(run["axis"], axis)
    row = index.iloc[0]
    t = embed_video(video_path(row, cfg), run)
    rows = np.flatnonzero((lab.traj_id == row.traj_id).to_numpy())
    assert len(t) == len(rows) and t.start_s.tolist() == lab.start_s.iloc[rows].tolist()
    z_tol = encoder_rho(k_max=9 * 64)               # the smoke encoder (width 1/8): 3x3 convolutions over 64 channels
    np.testing.assert_allclose(t[emb_cols(t)].to_numpy(), stored[rows], rtol=0, atol=z_tol)
    # s = z . axis: |ds| <= max|dz| * |axis|_1 <= max|dz| * sqrt(D) for the unit axis
    np.testing.assert_allclose(t.score, stored[rows].astype(np.float64) @ axis, rtol=0,
                               atol=z_tol * np.sqrt(len(axis)))
    assert (t.person > 0).all()                      # the humanoid is found in every window


def test_embed_writes_csv_plot_and_a_report_line_per_video(smoke_run, tmp_path, capsys):
    run = copy_run(smoke_run, tmp_path)              # the default output goes into the run's eval folder
    person_video(tmp_path / "walk.mp4")
    write_video(tmp_path / "empty.mp4", np.full((40, 48, 64, 3), 120, np.uint8), 10.0)
    person_video(tmp_path / "short.mp4", n=3, step=20)
    (tmp_path / "bad.mp4").write_bytes(b"not a video")
    videos = [str(tmp_path / f"{n}.mp4") for n in ("walk", "empty", "short", "bad")]
    assert main(["embed", *videos, "--run", str(run), "--device", "cpu"]) == 1   # some videos failed
    cap = capsys.readouterr()
    key = smoke_run.eval_dir.name
    assert cap.out.splitlines()[0].startswith(f"run {run} (trained on simfall), evaluation {key} (target union, "
                                              f"best.pt), axis: the run's own")
    errs = cap.err.strip().splitlines()
    assert errs[0].startswith("warning: ") and "trained on SimFall alone" in errs[0] and "--axis-from" in errs[0]
    assert [e.split(": ", 2)[1] for e in errs[1:]] == [videos[1], videos[3]]
    out = run / "eval" / key / "embed"
    rep = pd.read_csv(out / "embed_report.csv")
    assert rep.status.tolist() == ["ok", "no_person", "ok", "unreadable"]
    assert rep.n_windows[2] == 1                     # shorter than a window: one window, as in the pipeline
    w = smoke_run.cfg.windows
    t = pd.read_csv(out / "walk_windows.csv")
    assert len(t) == int((4.0 - w.length_s) / w.stride_s) + 1 == rep.n_windows[0]
    z = t[emb_cols(t)].to_numpy()
    assert z.shape[1] == smoke_run.cfg.train.embed_dim
    assert np.allclose(np.linalg.norm(z, axis=1), 1, atol=1e-4)
    assert np.allclose(t.score, z @ np.asarray(smoke_run.metrics["best"]["union"]["train"]["axis"]), atol=1e-5)
    assert (t.person > 0).all() and (pd.read_csv(out / "empty_windows.csv").person == 0).all()
    assert (out / "walk_score.png").stat().st_size and (out / "walk_score.pdf").exists()
    assert paths.read_json(out / "embed.json")["eval_key"] == key


def test_the_eval_folder_or_another_evaluation_can_be_named(smoke_run, tmp_path, capsys):
    person_video(tmp_path / "walk.mp4")
    edir = smoke_run.eval_dir
    assert main(["embed", str(tmp_path / "walk.mp4"), "--run", str(edir), "--out", str(tmp_path / "a"),
                 "--no-plot"]) == 0
    assert f"evaluation {edir.name} " in capsys.readouterr().out
    run = copy_run(smoke_run, tmp_path)
    (run / "eval" / edir.name).rename(run / "eval" / "older")
    assert main(["embed", str(tmp_path / "walk.mp4"), "--run", str(run), "--eval", "older",
                 "--out", str(tmp_path / "b"), "--no-plot"]) == 0
    a, b = pd.read_csv(tmp_path / "a" / "walk_windows.csv"), pd.read_csv(tmp_path / "b" / "walk_windows.csv")
    pd.testing.assert_frame_equal(a, b)


def test_a_run_without_its_evaluation_names_the_command_that_evaluates_it(smoke_run, tmp_path, capsys):
    run = copy_run(smoke_run, tmp_path)
    info = paths.read_json(run / "run.json")
    info["config"]["evaluation"]["bootstrap"] = 7    # evaluated elsewhere: not under the smoke settings
    paths.write_json(run / "run.json", info)
    assert main(["embed", "x.mp4", "--run", str(run)]) == 2
    line = one_error_line(capsys)
    assert f"evaluations in this folder: {smoke_run.eval_dir.name} (--eval KEY" in line
    cmd = line.split("evaluate it with: ", 1)[1].split(" (which evaluates")[0]
    assert cmd == "python -m pharl_lib train --profile smoke --method pharl --seed 0 --set evaluation.bootstrap=7"
    argv = shlex.split(cmd)[3:]                      # the command's own config keys the evaluation embed wants
    sets = [argv[i + 1] for i, a in enumerate(argv) if a == "--set"]
    cfg = load_config(argv[argv.index("--profile") + 1], sets=sets)
    missing = pipeline.eval_key(cfg, pipeline.labels(cfg, progress=False))
    assert f"no evaluation {missing} " in line and missing != smoke_run.eval_dir.name


def test_folders_that_are_not_runs_say_what_embed_reads(smoke_run, tmp_path, capsys):
    with pytest.raises(EmbedError, match="does not exist"):
        load_run(tmp_path / "nope")
    old = copy_run(smoke_run, tmp_path)             # the layout before per-evaluation folders
    shutil.move(old / "eval" / smoke_run.eval_dir.name / "metrics.json", old / "metrics.json")
    (old / "run.json").unlink()
    assert main(["embed", "x.mp4", "--run", str(old)]) == 2
    line = one_error_line(capsys)
    assert "older layout" in line and "<run>/eval/<evaluation key>/metrics.json" in line
    (tmp_path / "empty").mkdir()
    with pytest.raises(EmbedError, match="not a training run folder .* embed reads <run>/run.json"):
        load_run(tmp_path / "empty")
    (old / "metrics.json").unlink()
    shutil.copy(smoke_run.run_dir / "run.json", old / "run.json")
    (old / "best.pt").unlink()
    with pytest.raises(EmbedError, match=r"best.pt: missing encoder checkpoint .*python -m pharl_lib train "
                                         r"--profile smoke --method pharl --seed 0"):
        load_run(old)
    with pytest.raises(EmbedError, match="no target 'nosuch'; targets: union, gt_union"):
        load_run(smoke_run.run_dir, target="nosuch")


def test_the_real_gmdcsa_fall_clip(smoke_run, shared_data, tmp_path):
    """The code path of figures/embed_real_fall (pharl_lib/studies/embed_real_fall.py): a real fall video through the CLI."""
    video = shared_data / "gmdcsa24" / "Subject 4" / "Fall" / "01.mp4"
    if not video.exists():
        pytest.skip(f"{video} not present")
    assert main(["embed", str(video), "--run", str(smoke_run.run_dir), "--out", str(tmp_path)]) == 0
    t = pd.read_csv(tmp_path / "01_windows.csv")
    assert len(t) >= 5 and t.score.notna().all() and (t.person > 0).mean() > 0.5
    assert (tmp_path / "01_score.png").exists()


def test_axis_from_a_dataset_without_contact_windows_is_refused(smoke_run, tmp_path, monkeypatch):
    """--axis-from needs a labelled contact window: a dataset whose windows are all Supported is refused,
    with a message naming it."""
    from pharl_lib import embed as E
    from pharl_lib.pipeline import sim_to_real as R

    run = E.load_run(copy_run(smoke_run, tmp_path), device="cpu")
    lab = pd.DataFrame({"traj_id": ["a", "a", "b"], "union": [0, 0, 0], "subject": ["s1", "s1", "s2"]})
    monkeypatch.setattr(R, "real_world", lambda cfg, ds: (cfg, lab, np.zeros((3, 4, 48, 64, 3), np.uint8)))
    with pytest.raises(E.EmbedError, match="--axis-from gmdcsa24: none of its 3 windows has a Trunk or Head"):
        E.axis_from(run, "gmdcsa24")


def test_axis_from_fits_eq8_on_the_datasets_windows(smoke_run, tmp_path, monkeypatch):
    """The refitted axis is Eq. 8 on the dataset's embedded windows (Head centroid, else Trunk-or-Head)."""
    from pharl_lib import embed as E
    from pharl_lib.evaluation.metrics import severity_axis
    from pharl_lib.learning.inference import embed_clips
    from pharl_lib.pipeline import sim_to_real as R

    run = E.load_run(copy_run(smoke_run, tmp_path), device="cpu")
    arr = np.random.default_rng(0).integers(0, 255, (6, 4, 48, 64, 3), dtype=np.uint8)
    lab = pd.DataFrame({"traj_id": list("aabbcc"), "union": [0, 1, 0, 1, 0, 0], "subject": list("xxyyzz")})
    monkeypatch.setattr(R, "real_world", lambda cfg, ds: (cfg, lab, arr))
    axis, info = E.axis_from(run, "gmdcsa24")
    z = embed_clips(run["model"], arr)
    np.testing.assert_allclose(axis, severity_axis(z, np.array([0, 2, 0, 2, 0, 0])), atol=1e-6)
    assert info == {"dataset": "gmdcsa24", "windows": 6, "contact_windows": 2, "head_windows": 0, "clips": 3}
