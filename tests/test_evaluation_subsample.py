"""The probes' train subsample (evaluation.probe_max_windows): the full fit below the cap, a stratified,
seeded, trajectory-grouped subsample above it, and the one-BLAS-thread probe solver."""
import numpy as np
import pytest

from pharl_lib.config import ConfigError, EvalConfig, PROBE_MIN_WINDOWS, load_config
from pharl_lib.evaluation import probes as PR
from pharl_lib.evaluation import protocol as P
from pharl_lib.seeding import rng

from test_metrics import toy


def _strata(n, seed=0):
    g = rng(seed, "strata")
    return g.choice(6, n, p=[0.45, 0.2, 0.15, 0.1, 0.07, 0.03])


def test_probe_subsample_keeps_everything_at_or_below_the_cap():
    s = _strata(800)
    for cap in (0, 800, 5000):
        assert np.array_equal(PR.probe_subsample(s, cap, 0), np.arange(800))


def test_probe_subsample_is_stratified_seeded_and_exact_in_size():
    s = _strata(3000)
    idx = PR.probe_subsample(s, 700, seed=3)
    assert idx.size == 700 and np.all(np.diff(idx) > 0) and idx.max() < 3000      # sorted, unique
    n_all = np.bincount(s, minlength=6)
    n_sub = np.bincount(s[idx], minlength=6)
    assert np.all(n_sub >= 1)
    assert np.all(np.abs(n_sub - n_all * 700 / 3000) <= 1.0)                    # largest-remainder shares
    assert np.array_equal(idx, PR.probe_subsample(s, 700, seed=3))                 # deterministic
    assert not np.array_equal(idx, PR.probe_subsample(s, 700, seed=4))             # the seed matters
    rare = np.zeros(3000, dtype=int)
    rare[:2] = 1                                                                  # a stratum of 2 in 3000
    assert (rare[PR.probe_subsample(rare, 500, 0)] == 1).sum() >= 1


def _big_toy():
    return toy(seed=1, n_traj=240, per=8)          # ~960 train windows


def _same(a, b):
    for key in ("metrics", "ci", "category_means", "knn", "poa_pairs", "axis"):
        assert a[key] == b[key], key
    for key, v in a["scores"].items():
        assert v == b["scores"][key], key


def test_evaluate_below_the_cap_is_the_full_fit():
    z, df = _big_toy()
    n_tr = int((df.split == "train").sum())
    full = P.evaluate(z, df, "union", {"bootstrap": 30, "poa_pairs": 2000, "probe_max_windows": 0}, seed=0)
    capped = P.evaluate(z, df, "union", {"bootstrap": 30, "poa_pairs": 2000, "probe_max_windows": n_tr}, seed=0)
    _same(full, capped)
    assert capped["settings"]["probe"]["fit_windows"] == n_tr


def test_evaluate_above_the_cap_fits_the_probes_on_the_subsample():
    z, df = _big_toy()
    tr = (df.split == "train").to_numpy()
    cfg = {"bootstrap": 30, "poa_pairs": 2000, "probe_max_windows": 500}
    a = P.evaluate(z, df, "union", cfg, seed=0)
    _same(a, P.evaluate(z, df, "union", cfg, seed=0))                               # deterministic
    assert a["settings"]["probe"]["fit_windows"] == 500
    full = P.evaluate(z, df, "union", {**cfg, "probe_max_windows": 0}, seed=0)
    assert a["axis"] == full["axis"]                                                # axis: whole train split
    assert a["metrics"]["spearman_rho"] == full["metrics"]["spearman_rho"]
    assert a["scores"]["contact"] != full["scores"]["contact"]                      # the probes did change
    # the probe is the one fitted on exactly the stratified subsample
    y, fall = df["union"].to_numpy(), df["fall"].to_numpy().astype(int)
    rows = np.flatnonzero(tr)[PR.probe_subsample(y[tr] * 2 + fall[tr], 500, 0)]
    p = PR.fit_linear_probe(z[rows], (y[rows] > 0).astype(int), groups=df.traj_id.astype(str).to_numpy()[rows])
    te = (df.split == "test").to_numpy()
    assert np.array_equal(p.scores(z[te]), np.asarray(a["scores"]["contact"]))
    assert p.C == a["settings"]["probe"]["contact_C"]
    # and still close to the full probe on this easy problem
    assert abs(a["metrics"]["contact_auc"] - full["metrics"]["contact_auc"]) < 0.05


def test_probe_fits_run_on_one_blas_thread(monkeypatch):
    from threadpoolctl import threadpool_info
    from sklearn.linear_model import LogisticRegression

    seen = []
    fit = LogisticRegression.fit

    def spy(self, *a, **k):
        seen.append({i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"})
        return fit(self, *a, **k)

    monkeypatch.setattr(LogisticRegression, "fit", spy)
    z, df = toy(seed=2)
    tr = (df.split == "train").to_numpy()
    PR.fit_linear_probe(z[tr], df["fall"].to_numpy()[tr].astype(int), groups=df.traj_id.to_numpy()[tr])
    assert len(seen) > len(PR.PROBE_CS)          # the CV path's fits and the refit
    assert all(s == {1} for s in seen)


def test_probe_max_windows_is_validated():
    assert EvalConfig().probe_max_windows >= 1232          # the cpu profile's train split: unchanged
    assert load_config("cpu", sets=["evaluation.probe_max_windows=0"]).evaluation.probe_max_windows == 0
    assert load_config("cpu", sets=[f"evaluation.probe_max_windows={PROBE_MIN_WINDOWS}"])
    with pytest.raises(ConfigError, match="evaluation.probe_max_windows"):
        load_config("cpu", sets=[f"evaluation.probe_max_windows={PROBE_MIN_WINDOWS - 1}"])
