"""Paired comparisons: the fast bootstrap metrics against the plain ones, and what is refused."""
import numpy as np
import pytest

from pharl_lib.evaluation import metrics as M
from pharl_lib.evaluation.compare import ComparisonError, RunScores, paired_difference
from pharl_lib.evaluation.metrics import fast_metrics
from pharl_lib.seeding import rng


def _run(name, signal, seed, n_traj=30, per=8, window_id=None, y=None):
    g = rng(seed, "run", name)
    traj = np.repeat([f"t{i:02d}" for i in range(n_traj)], per)
    yy = np.asarray(y) if y is not None else rng(0, "labels").choice([0, 0, 0, 1, 1, 2], size=traj.size)
    s = signal * yy + g.normal(0, 1, traj.size)
    emb = np.c_[s, g.normal(0, 1, (traj.size, 3))]
    fall_t = (yy > 0) | (rng(0, "fall").random(traj.size) < 0.3)
    return RunScores(name=name, split="world", target="union", world="w0",
                     window_id=np.array(window_id if window_id is not None else [f"w{i}" for i in range(traj.size)]),
                     traj=traj, y=yy, s=s, contact=s + g.normal(0, 0.5, traj.size), fall=s + g.normal(0, 1, traj.size),
                     fall_t=fall_t.astype(int), emb=emb)


def test_fast_metrics_equal_the_plain_metrics_on_resamples_with_ties():
    r = _run("a", 1.0, 0)
    S, count, bclass, _ = M._block_distance_sums(r.emb, r.y, r.traj)
    g = rng(3, "pick")
    for _ in range(5):
        idx = g.integers(0, r.y.size, r.y.size)          # duplicates: tied scores, as in the bootstrap
        s_, y_ = np.round(r.s[idx], 1), r.y[idx]         # rounding adds ties across windows too
        fast = fast_metrics(s_, y_, r.contact[idx], r.fall_t[idx], r.fall[idx], lambda: 1.0)
        plain = M._test_metrics(s_, y_, r.contact[idx], r.fall_t[idx], r.fall[idx], lambda: 1.0)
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
    other_world.world = "w1"
    with pytest.raises(ComparisonError, match="different evaluation worlds"):
        paired_difference([a], [other_world], n_boot=5)
