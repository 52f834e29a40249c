"""Paired comparisons: the fast bootstrap metrics against the plain ones, and what is refused."""
import numpy as np
import pandas as pd
import pytest

from pharl_lib.evaluation import metrics as M
from pharl_lib.evaluation.compare import ComparisonError, RunScores, paired_difference
from pharl_lib.evaluation.resample import ResampleMetrics, fast_metrics
from pharl_lib.seeding import rng


def _run(name, signal, seed, n_traj=30, per=8, window_id=None, y=None):
    g = rng(seed, "run", name)
    traj = np.repeat([f"t{i:02d}" for i in range(n_traj)], per)
    yy = np.asarray(y) if y is not None else rng(0, "labels").choice([0, 0, 0, 1, 1, 2], size=traj.size)
    s = signal * yy + g.normal(0, 1, traj.size)
    emb = np.c_[s, g.normal(0, 1, (traj.size, 3))]
    fall_t = (yy > 0) | (rng(0, "fall").random(traj.size) < 0.3)
    return RunScores(name=name, split="world", target="union", eval_world="w0",
                     window_id=np.array(window_id if window_id is not None else [f"w{i}" for i in range(traj.size)]),
                     traj=traj, y=yy, s=s, contact=s + g.normal(0, 0.5, traj.size), fall=s + g.normal(0, 1, traj.size),
                     fall_t=fall_t.astype(int), emb=emb)


def test_fast_metrics_equal_the_plain_metrics_on_resamples_with_ties():
    r = _run("a", 1.0, 0)
    S, count, bclass, _ = M.block_distance_sums(r.emb, r.y, r.traj)
    g = rng(3, "pick")
    for _ in range(5):
        idx = g.integers(0, r.y.size, r.y.size)          # duplicates: tied scores, as in the bootstrap
        s_, y_ = np.round(r.s[idx], 1), r.y[idx]         # rounding adds ties across windows too
        fast = fast_metrics(s_, y_, r.contact[idx], r.fall_t[idx], r.fall[idx], lambda: 1.0)
        plain = M.split_metrics(s_, y_, r.contact[idx], r.fall_t[idx], r.fall[idx], lambda: 1.0)
        for k in M.METRICS:
            assert fast[k] == pytest.approx(float(plain[k]), abs=1e-10), k


def test_a_method_against_itself_differs_by_nothing():
    a = [_run("a", 1.0, s) for s in range(2)]
    d = paired_difference(a, a, n_boot=50).set_index("metric")
    assert np.allclose(d["delta"], 0) and np.allclose(d["lo"], 0) and np.allclose(d["hi"], 0)


def test_a_real_effect_has_an_interval_above_zero():
    strong = [_run("strong", 1.5, s) for s in range(3)]
    weak = [_run("weak", 0.0, s) for s in range(3)]
    d = paired_difference(strong, weak, n_boot=200).set_index("metric")
    assert d.loc["spearman_rho", "lo"] > 0 and d.loc["poa_macro", "lo"] > 0
    assert d.loc["spearman_rho", "a_sd"] > 0 and d.loc["spearman_rho", "p_le_0"] == 0.0
    back = paired_difference(weak, strong, n_boot=200).set_index("metric")
    assert back.loc["spearman_rho", "delta"] == pytest.approx(-d.loc["spearman_rho", "delta"])


def test_other_windows_or_labels_or_worlds_are_refused():
    a = _run("a", 1.0, 0)
    other_windows = _run("b", 1.0, 1, window_id=[f"x{i}" for i in range(240)])
    with pytest.raises(ComparisonError, match="different windows"):
        paired_difference([a], [other_windows], n_boot=5)
    other_labels = _run("c", 1.0, 1, y=np.zeros(240, int) + (np.arange(240) % 3 == 0))
    with pytest.raises(ComparisonError, match="different 'union' labels"):
        paired_difference([a], [other_labels], n_boot=5)
    other_world = _run("d", 1.0, 1)
    other_world.eval_world = "w1"
    with pytest.raises(ComparisonError, match="different evaluation worlds"):
        paired_difference([a], [other_world], n_boot=5)


@pytest.mark.parametrize("rounding", [None, 1, 0])
def test_weighted_resample_metrics_equal_the_materialised_resample(rounding):
    """ResampleMetrics(w) on trajectory multiplicities == fast_metrics on the copied windows, PCR included."""
    r = _run("a", 1.0, 0)
    rd = (lambda v: v) if rounding is None else (lambda v: np.round(v, rounding))   # ties across windows
    s, contact, fall = rd(r.s), rd(r.contact), rd(r.fall)
    codes, traj = np.unique(r.traj, return_inverse=True)
    blocks = M.block_distance_sums(r.emb, r.y, r.traj)
    S, count, bclass, bgroup = blocks
    fastw = ResampleMetrics(s, r.y, contact, r.fall_t, fall, blocks)
    members = [np.flatnonzero(traj == t) for t in range(codes.size)]
    g = rng(5, "pick")
    for _ in range(6):
        pick = g.integers(0, codes.size, codes.size)
        idx = np.concatenate([members[t] for t in pick])
        mult = np.bincount(pick, minlength=codes.size).astype(float)
        ref = fast_metrics(s[idx], r.y[idx], contact[idx], r.fall_t[idx], fall[idx],
                           lambda: M.pcr_from_blocks(S, count, bclass, mult[bgroup]))
        got = fastw(mult[traj], mult[bgroup])
        for k in M.METRICS:
            assert got[k] == pytest.approx(ref[k], abs=1e-9), k
        means = [s[idx][r.y[idx] == c].mean() for c in range(3)]
        assert np.allclose(fastw.class_means(mult[traj]), means)


def test_weighted_metrics_are_undefined_where_a_resample_has_one_class():
    r = _run("a", 1.0, 0, y=np.zeros(240, int))
    fastw = ResampleMetrics(r.s, r.y, r.contact, r.fall_t, r.fall, M.block_distance_sums(r.emb, r.y, r.traj))
    out = fastw(np.ones(240), np.ones(30))
    assert np.isnan(out["spearman_rho"]) and np.isnan(out["contact_auc"]) and np.isfinite(out["fall_auc"])


def test_paired_table_compares_one_method_with_each_other_on_every_split(monkeypatch):
    from pharl_lib import pipeline
    from pharl_lib.config import load_config

    signal = {"pharl": 1.5, "vanilla": 0.0, "bt": 1.5}

    def fake_scores(cfg, method, seeds, split, target, **_):
        if target == "gt_union":
            raise ComparisonError("no such target")
        return [_run(method, signal[method], s) for s in seeds]

    monkeypatch.setattr(pipeline.runs, "run_scores", fake_scores)
    monkeypatch.setattr(pipeline.runs, "world", lambda cfg, progress: (None, None))
    cfg = load_config("smoke", {"evaluation": {"bootstrap": 100}})
    t = pipeline.paired_table(cfg, "pharl", ["vanilla", "bt"], seeds=[0, 1])
    assert set(t.split) == {"world", "test"} and set(t.target) == {"union"} and set(t.other) == {"vanilla", "bt"}
    assert len(t) == 2 * 2 * len(M.METRICS)
    rho = t[t.metric == "spearman_rho"].set_index(["split", "other"])
    assert (rho.xs("vanilla", level="other").lo > 0).all()          # a real effect is decisive
    assert (rho.xs("bt", level="other").lo < 0).all() and (rho.xs("bt", level="other").hi > 0).all()


def test_two_processes_and_a_shared_cache_give_the_serial_difference():
    """Each run is resampled apart (in worker processes, once per run) yet the draws stay paired: the same
    table as one process computing both sides in one loop."""
    from pharl_lib.evaluation.compare import _Scorer, _boot_key, bootstrap_runs

    a = [_run("pharl/0", 1.0, 0), _run("pharl/1", 1.0, 1)]
    b = [_run("vanilla/0", 0.3, 0), _run("vanilla/1", 0.3, 1)]
    serial = paired_difference(a, b, n_boot=60, seed=4)
    cache: dict = {}
    bootstrap_runs(a + b, n_boot=60, seed=4, workers=2, cache=cache)
    assert len(cache) == 4
    pooled = paired_difference(a, b, n_boot=60, seed=4, cache=cache)
    pd.testing.assert_frame_equal(serial, pooled, check_exact=True)
    # a resample of A alone, by hand, is the one the pair saw
    g = rng(4, "paired-bootstrap")
    pick = g.integers(0, 30, 30)
    mult = np.bincount(pick, minlength=30).astype(float)
    first = _Scorer(a[0])(mult)
    row = cache[_boot_key(a[0], 60, 4, M.METRICS)][1][0]
    assert np.allclose(row, [first[m] for m in M.METRICS], equal_nan=True)
