"""The sim-to-real scorecard (pharl_lib.evaluation.sim_to_real): its metrics against plain references, the
leave-one-subject-out axis, the clip bootstrap and the paired comparison."""
import numpy as np
import pandas as pd
import pytest

from pharl_lib.evaluation import sim_to_real as S
from pharl_lib.evaluation.metrics import MetricError, roc_auc, spearman_rho

from as_real import as_real


def _real_windows(n_clips=8, per_clip=6, seed=0):
    """Clips of 4 subjects: even clips falls (Supported, then Trunk / Head windows), odd clips daily activity."""
    gen = np.random.default_rng(seed)
    rows = []
    for c in range(n_clips):
        fall = c % 2 == 0
        for w in range(per_clip):
            y = 0 if not fall or w < 3 else (2 if (w == 3 and c % 4 == 0) else 1)
            rows.append({"window_id": f"c{c}_w{w}", "traj_id": f"c{c}", "subject": str(c % 4), "fall": fall,
                         "union": y})
    win = pd.DataFrame(rows)
    # embeddings: the label along dimension 0 plus noise in 7 others
    z = np.concatenate([win.union.to_numpy(float)[:, None] + 0.3 * gen.standard_normal((len(win), 1)),
                        gen.standard_normal((len(win), 7))], axis=1)
    return win, z


def test_metrics_equal_plain_references():
    win, z = _real_windows()
    axis = np.eye(8)[0]
    r, _ = S.real_scores("m/0", z, win, axis)
    card = S.scorecard(r, n_boot=0)
    s = z @ axis
    assert card["rho_own"]["value"] == pytest.approx(spearman_rho(s, win.union.to_numpy()), abs=1e-12)
    assert card["contact_auc_own"]["value"] == pytest.approx(roc_auc(win.union.to_numpy() > 0, s), abs=1e-12)
    top = pd.Series(s).groupby(win.traj_id).max()
    fall = win.groupby("traj_id").fall.first()
    assert card["clip_fall_auc_own"]["value"] == pytest.approx(roc_auc(fall[top.index].to_numpy(), top.to_numpy()),
                                                               abs=1e-12)
    assert card["n_clips"] == 8 and card["n_windows"] == len(win)


def test_a_reversed_axis_scores_backwards_and_the_refitted_axis_recovers():
    win, z = _real_windows()
    r, notes = S.real_scores("m/0", z, win, -np.eye(8)[0])
    card = S.scorecard(r, n_boot=50)
    assert card["rho_own"]["value"] < -0.5
    assert card["rho_loso"]["value"] > 0.5          # fitted on the other subjects' labels: the right way round
    assert len(notes) == 4 and all("axis from" in n for n in notes)


def test_loso_axis_never_sees_the_held_out_subject():
    win, z = _real_windows()
    z2 = z.copy()
    held = (win.subject == "1").to_numpy()
    z2[held, 1:] += 100.0          # moving subject 1's windows cannot change the axis its windows are scored by
    s1, _ = S.loso_axis_scores(z, win.union, win.subject)
    s2, _ = S.loso_axis_scores(z2, win.union, win.subject)
    axis_other = S.severity_axis(z[~held], win.union.to_numpy()[~held])
    np.testing.assert_allclose(s2[held], z2[held] @ axis_other, rtol=1e-12)
    assert not np.allclose(s1[~held], s2[~held])      # the others' axes did see subject 1


def test_loso_falls_back_to_the_contact_axis_and_says_so():
    win, z = _real_windows()
    win = win.assign(union=win.union.clip(upper=1))      # no Head window anywhere
    _, notes = S.loso_axis_scores(z, win.union, win.subject)
    assert all("contact axis" in n for n in notes)


def test_bootstrap_interval_holds_the_point_value_and_is_seeded():
    win, z = _real_windows()
    r, _ = S.real_scores("m/0", z, win, np.eye(8)[0])
    a, b = S.scorecard(r, n_boot=200, seed=3), S.scorecard(r, n_boot=200, seed=3)
    assert a == b
    for m in S.METRICS:
        if np.isfinite(a[m]["value"]):
            assert a[m]["lo"] <= a[m]["value"] + 1e-9 and a[m]["value"] - 1e-9 <= a[m]["hi"]


def test_paired_bootstrap_of_a_method_with_itself_is_zero_and_refuses_other_windows():
    win, z = _real_windows()
    r, _ = S.real_scores("a/0", z, win, np.eye(8)[0])
    d = S.paired_clip_bootstrap([r], [r], n_boot=100)
    assert np.allclose(d.delta, 0) and np.allclose(d[["lo", "hi"]].to_numpy(), 0, equal_nan=True)
    other, _ = S.real_scores("b/0", z[:-6], win.iloc[:-6], np.eye(8)[0])
    with pytest.raises(MetricError, match="different real windows"):
        S.paired_clip_bootstrap([r], [other], n_boot=10)


def test_seed_mean_interval_is_the_mean_of_the_seeds_and_uses_the_paired_draws():
    win, z = _real_windows()
    gen = np.random.default_rng(3)
    runs = [S.real_scores(f"a/{k}", z + 0.5 * gen.standard_normal(z.shape), win, np.eye(8)[0])[0] for k in range(3)]
    b = S.seed_mean_bootstrap(runs, n_boot=200, seed=4)
    for m in ("rho_own", "contact_auc_own", "clip_fall_auc_own"):
        plain = np.mean([S.scorecard(r, 10, 0)[m]["value"] for r in runs])
        assert b[m]["value"] == pytest.approx(plain, abs=1e-12)
        assert b[m]["lo"] <= b[m]["value"] <= b[m]["hi"]
    # the same seed means as the paired comparison's, and an interval that moves with the seed's draws
    d = S.paired_clip_bootstrap(runs, runs[:1], n_boot=200, seed=4).set_index("metric")
    assert d.loc["rho_own", "a_mean"] == pytest.approx(b["rho_own"]["value"])
    assert S.seed_mean_bootstrap(runs, n_boot=200, seed=4) == b
    assert S.seed_mean_bootstrap(runs, n_boot=200, seed=5)["rho_own"]["lo"] != b["rho_own"]["lo"]


def test_missing_columns_and_mismatched_embeddings_are_refused():
    win, z = _real_windows()
    with pytest.raises(MetricError, match="subject"):
        S.real_scores("m/0", z, win.drop(columns="subject"), np.eye(8)[0])
    with pytest.raises(MetricError, match="do not match"):
        S.real_scores("m/0", z[:5], win, np.eye(8)[0])


# ------------------------------------------------------------------- the pipeline: runs scored on "real" windows

def test_run_real_scores_use_the_runs_own_axis_and_cache_the_embedding(smoke_run, restore_torch_globals):
    from pharl_lib.learning.inference import embed_clips, load_encoder
    from pharl_lib.pipeline import sim_to_real as R

    _, lab, arr = as_real(smoke_run.cfg)
    lab.attrs["clips_key"] = "smoke-as-real"
    rs, notes = R.run_real_scores(smoke_run.cfg, "pharl", 0, lab, arr)
    axis = np.asarray(smoke_run.metrics["best"]["union"]["train"]["axis"])
    z = embed_clips(load_encoder(smoke_run.run_dir / "best.pt", "cpu"), arr)
    np.testing.assert_allclose(rs.s_own, z @ axis, atol=1e-5)
    cached = list((smoke_run.eval_dir / "real").glob("*/embeddings_best.npy"))
    assert len(cached) == 1
    again, _ = R.run_real_scores(smoke_run.cfg, "pharl", 0, lab, arr)
    np.testing.assert_array_equal(again.s_own, rs.s_own)          # read back from the cache: the same bytes
    assert len(notes) == 3
    cached[0].write_bytes(b"")                   # what a machine that stopped mid-write can leave behind
    with pytest.warns(UserWarning, match="unreadable cached embedding"):
        healed, _ = R.run_real_scores(smoke_run.cfg, "pharl", 0, lab, arr)
    np.testing.assert_allclose(healed.s_own, rs.s_own, atol=1e-5)  # recomputed, not read as a result
    assert cached[0].stat().st_size > 0


def test_finetuned_runs_never_see_the_subject_they_score(smoke_run, restore_torch_globals, monkeypatch):
    from pharl_lib.pipeline import sim_to_real as R

    _, lab, arr = as_real(smoke_run.cfg)
    lab.attrs["clips_key"] = "smoke-as-real"
    seen = []
    import pharl_lib.learning.train as T

    real_train_run = T.train_run

    def spy(cfg, clips, windows, *a, **k):
        seen.append((set(windows.subject[windows.split == "train"]), set(windows.subject[windows.split == "test"]),
                     k.get("init")))
        return real_train_run(cfg, clips, windows, *a, **k)

    monkeypatch.setattr(T, "train_run", spy)
    rs = R.finetune_scores(smoke_run.cfg, "pharl", 0, lab, arr, start="simfall", train_overrides={"epochs": 1})
    assert len(seen) == 3
    for train_subj, test_subj, init in seen:
        assert len(test_subj) == 1 and not train_subj & test_subj
        assert init is not None and str(init[0]).endswith("best.pt")
    assert np.isfinite(rs.s_own).any() and np.array_equal(rs.s_own, rs.s_loso, equal_nan=True)
    with pytest.raises(ValueError, match="start must be"):
        R.finetune_scores(smoke_run.cfg, "pharl", 0, lab, arr, start="imagenet")


def test_scorecard_scores_a_method_from_the_config_it_was_routed_to(smoke_run, restore_torch_globals, monkeypatch):
    """A method given its own config (its chosen cell) is scored from that config's run, on the same windows."""
    from pharl_lib.config import with_overrides
    from pharl_lib.pipeline import sim_to_real as R

    _, lab, arr = as_real(smoke_run.cfg)
    lab.attrs["clips_key"] = "smoke-as-real"
    other = with_overrides(smoke_run.cfg, {"train": {"lr": smoke_run.cfg.train.lr * 10}})   # no run trained
    trained = smoke_run.cfg.section_hash("train")
    real_train = R.train

    def only_the_trained_run(cfg, *a, **k):
        assert cfg.section_hash("train") == trained, "scored a config the method was not routed to"
        return real_train(cfg, *a, **k)

    monkeypatch.setattr(R, "train", only_the_trained_run)
    card, runs = R.scorecard_rows(other, ["pharl"], [0], world=(other, lab, arr), n_boot=50,
                                  configs={"pharl": smoke_run.cfg})
    direct, _ = R.run_real_scores(smoke_run.cfg, "pharl", 0, lab, arr)
    np.testing.assert_array_equal(runs["pharl"][0].s_own, direct.s_own)
    assert list(card.method) == ["pharl"] and np.isfinite(card.rho_own).all()
    with pytest.raises(AssertionError, match="not routed"):
        R.scorecard_rows(other, ["pharl"], [0], world=(other, lab, arr), n_boot=50)
