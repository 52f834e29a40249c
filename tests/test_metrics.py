"""Metrics of paper §4.2 / §4.6 against hand-computed cases, brute-force references and scipy/sklearn."""
import itertools

import numpy as np
import pandas as pd
import pytest
from scipy import stats
from scipy.spatial.distance import cdist, pdist
from sklearn.metrics import average_precision_score, roc_auc_score

from pharl_lib.config import EvalConfig
from pharl_lib.evaluation import metrics as M
from pharl_lib.evaluation import probes as PR
from pharl_lib.evaluation import protocol as P
from pharl_lib.evaluation.metrics import MetricError
from pharl_lib.seeding import rng


def brute_poa(s, y):
    """O(n^2) reference: mean over class pairs a<b of P(s_i < s_j) + 0.5 P(tie), i in a, j in b."""
    accs = {}
    for a, b in itertools.combinations(sorted(set(y.tolist())), 2):
        tot = [1.0 if s[i] < s[j] else 0.5 if s[i] == s[j] else 0.0
               for i in np.flatnonzero(y == a) for j in np.flatnonzero(y == b)]
        accs[(a, b)] = float(np.mean(tot))
    return accs


def brute_pcr(z, y):
    d = cdist(z, z)
    n = len(y)
    off = ~np.eye(n, dtype=bool)
    same = (y[:, None] == y[None, :]) & off
    diff = y[:, None] != y[None, :]
    return d[diff].mean() / d[same].mean()


def toy(seed=0, n_traj=60, per=8, dim=6, sep=1.0):
    """A small windows table + embeddings where the label moves the embedding along e0."""
    g = rng(seed, "toy")
    rows, embs = [], []
    for t in range(n_traj):
        split = ("train", "val", "test")[t % 3 if t % 3 != 1 else (1 if t % 6 == 1 else 0)]
        fall = bool(t % 2)
        lab = int(g.choice(3, p=[0.4, 0.35, 0.25])) if fall else 0
        for w in range(per):
            yv = lab if w >= per // 2 else 0
            rows.append({"window_id": len(rows), "traj_id": f"tr{t:03d}", "split": split, "fall": fall, "union": yv})
            embs.append(g.normal(size=dim) + sep * yv * np.eye(dim)[0] + sep * fall * np.eye(dim)[1])
    return np.asarray(embs), pd.DataFrame(rows)


# ---------------------------------------------------------------------------------------- axis

def test_severity_axis_orientation_and_scores():
    z = np.array([[-1.0, 0.2, 0.0], [-1.0, -0.2, 0.0], [0.0, 0.0, 5.0], [1.0, 0.3, 0.0], [1.0, -0.3, 0.0]])
    y = np.array([0, 0, 1, 2, 2])
    v = M.severity_axis(z, y)
    np.testing.assert_allclose(v, [1.0, 0.0, 0.0], atol=1e-12)  # Supported -> Head, unit length; Trunk ignored
    s = M.severity_scores(np.array([[2.0, 3.0, 4.0], [-0.5, 1.0, 1.0]]), v)
    np.testing.assert_allclose(s, [2.0, -0.5])
    with pytest.raises(MetricError, match="Head"):
        M.severity_axis(z[:3], y[:3])
    with pytest.raises(MetricError, match="coincide"):
        M.severity_axis(np.ones((2, 3)), np.array([0, 2]))


# ------------------------------------------------------------------------------------- ordinal

def test_rank_correlations_match_scipy():
    g = rng(3)
    y = g.choice(3, 200)
    s = np.round(y * 0.3 + g.normal(size=200), 1)  # rounded: ties in s as well as in y
    assert M.spearman_rho(s, y) == pytest.approx(stats.spearmanr(s, y).statistic, abs=1e-12)
    assert M.kendall_tau_b(s, y) == pytest.approx(stats.kendalltau(s, y, variant="b").statistic, abs=1e-12)
    # hand case: perfectly monotone -> 1; tau-b with tied labels: 5 concordant of 5 untied-in-both pairs
    assert M.spearman_rho([0.1, 0.2, 0.3], [0, 1, 2]) == pytest.approx(1.0)
    s2, y2 = np.array([1.0, 2.0, 3.0, 4.0]), np.array([0, 0, 1, 2])
    # pairs: n0 = 6, tied in y: 1 -> n1 = 1; concordant 5, discordant 0 -> tau_b = 5 / sqrt(6 * 5)
    assert M.kendall_tau_b(s2, y2) == pytest.approx(5 / np.sqrt(30))


def test_poa_hand_cases():
    assert M.poa_macro([1, 2, 3, 4], [0, 0, 1, 1]) == 1.0
    assert M.poa_macro([4, 3, 2, 1], [0, 0, 1, 1]) == 0.0
    assert M.poa_macro([1, 2, 2], [0, 0, 1]) == pytest.approx(0.75)  # 1 correct + 1 tie over 2 pairs
    # three classes: (0,1) = 1, (0,2) = 1, (1,2): Trunk 3 vs Head 2.5 -> 0 ; macro = 2/3
    pairs = M.poa_pairwise([0.0, 3.0, 2.5], [0, 1, 2])
    assert pairs == {(0, 1): 1.0, (0, 2): 1.0, (1, 2): 0.0}
    assert M.poa_macro([0.0, 3.0, 2.5], [0, 1, 2]) == pytest.approx(2 / 3)
    # only the class pairs present count
    assert set(M.poa_pairwise([0.0, 1.0, 2.0], [0, 2, 2])) == {(0, 2)}


def test_poa_matches_brute_force_and_auc():
    g = rng(4)
    for trial in range(5):
        n = int(g.integers(5, 60))
        y = g.choice(3, n)
        y[:3] = [0, 1, 2]
        s = np.round(g.normal(size=n) + 0.4 * y, 1)
        ref = brute_poa(s, y)
        got = M.poa_pairwise(s, y)
        assert got.keys() == ref.keys()
        for k in ref:
            assert got[k] == pytest.approx(ref[k], abs=1e-12)
        assert M.poa_macro(s, y) == pytest.approx(np.mean(list(ref.values())), abs=1e-12)
    # two classes: POA equals the ROC-AUC of s
    y2 = g.choice([0, 2], 300)
    s2 = np.round(g.normal(size=300) + (y2 > 0), 1)
    assert M.poa_macro(s2, y2) == pytest.approx(roc_auc_score(y2 > 0, s2), abs=1e-12)


def test_poa_sampled_agrees_with_exact():
    g = rng(5)
    y = g.choice(3, 2000, p=[0.56, 0.34, 0.10])
    s = g.normal(size=2000) + 0.5 * y
    exact = M.poa_macro(s, y)
    est = M.poa_macro_sampled(s, y, 150_000, rng(0, "poa"))
    assert abs(est - exact) < 0.01
    assert est == M.poa_macro_sampled(s, y, 150_000, rng(0, "poa"))  # reproducible per seed


# ------------------------------------------------------------------------------------------ PCR

def test_pcr_hand_case_and_brute_force():
    z = np.array([[0.0], [1.0], [10.0], [11.0]])
    y = np.array([0, 0, 1, 1])
    # intra: |0-1| = |10-11| = 1 ; inter: 10, 11, 9, 10 -> mean 10
    assert M.pcr(z, y) == pytest.approx(10.0)
    g = rng(6)
    z = g.normal(size=(120, 5))
    y = g.choice(3, 120)
    assert M.pcr(z, y) == pytest.approx(brute_pcr(z, y), rel=1e-10)
    assert M.pcr(z, y) == pytest.approx(brute_pcr(z, y), rel=1e-10)
    # chunked block sums equal the plain pairwise sum
    S, count, bclass, _ = M.block_distance_sums(z, y, np.arange(120) % 7, chunk=17)
    assert S.sum() == pytest.approx(2 * pdist(z).sum(), rel=1e-10)
    assert count.sum() == 120


def test_pcr_bootstrap_weights_equal_materialised_pairs():
    """Block-weighted PCR = PCR over resampled windows, pairs of copies of one window left out."""
    g = rng(7)
    z = g.normal(size=(30, 3))
    y = g.choice(3, 30)
    groups = np.repeat(np.arange(6), 5)
    S, count, bclass, bgroup = M.block_distance_sums(z, y, groups)
    pick = np.array([0, 0, 3, 5, 5, 5])
    mult = np.bincount(pick, minlength=6).astype(float)
    got = M.pcr_from_blocks(S, count, bclass, mult[bgroup])
    idx = np.concatenate([np.flatnonzero(groups == t) for t in pick])
    zz, yy, orig = z[idx], y[idx], idx
    d = cdist(zz, zz)
    distinct = orig[:, None] != orig[None, :]
    same = (yy[:, None] == yy[None, :]) & distinct
    diff = yy[:, None] != yy[None, :]
    assert got == pytest.approx(d[diff].mean() / d[same].mean(), rel=1e-10)


# ---------------------------------------------------------------------------------------- k-NN

def test_knn_excludes_same_video_neighbours():
    z = np.array([[1.0, 0.0], [1.0, 0.001], [1.0, 0.2], [0.0, 1.0]])
    y = np.array([0, 1, 0, 1])
    vid = np.array(["A", "A", "B", "C"])
    res = M.knn_consistency(z, y, vid, k=1, seed=0)
    m = np.asarray(res["matrix"])
    # A0 -> B0 (not its twin A1), B0 -> A1, A1 -> B0, C1 -> B0
    np.testing.assert_allclose(m[:2, :2], [[0.5, 0.5], [1.0, 0.0]])
    assert res["diagonal"] == {"Supported": 0.5, "Trunk": 0.0}
    assert np.isnan(m[2]).all() and res["db_per_class"] == 2
    # without the exclusion (every window its own video) A0 would retrieve its twin A1 and itself
    res_all = M.knn_consistency(z, y, np.array(["A", "B", "C", "D"]), k=1, seed=0)
    assert res_all["diagonal"] != res["diagonal"]


def test_knn_matches_brute_force_and_balances_database():
    g = rng(8)
    n = 90
    z = g.normal(size=(n, 4))
    y = np.r_[np.zeros(50, int), np.ones(30, int), np.full(10, 2)]
    vid = np.repeat(np.arange(18), 5)
    k = 4
    res = M.knn_consistency(z, y, vid, k=k, seed=1)
    assert res["db_per_class"] == 10
    # rebuild the same database and retrieve by brute force
    gen = rng(1, "knn")
    db = np.sort(np.concatenate([gen.choice(np.flatnonzero(y == c), 10, replace=False) for c in range(3)]))
    zn = z / np.linalg.norm(z, axis=1, keepdims=True)
    counts = np.zeros((3, 3))
    for i in range(n):
        cand = [j for j in db if vid[j] != vid[i]]
        best = sorted(cand, key=lambda j: -zn[i] @ zn[j])[:k]
        assert all(vid[j] != vid[i] for j in best)
        for j in best:
            counts[y[i], y[j]] += 1
    np.testing.assert_allclose(res["matrix"], counts / counts.sum(1, keepdims=True), atol=1e-12)


# ------------------------------------------------------------------------------------ evaluate

def test_evaluate_end_to_end_against_sklearn():
    z, df = toy()
    cfg = EvalConfig(bootstrap=60, poa_pairs=5000)
    res = P.evaluate(z, df, "union", cfg, seed=0)
    assert list(res["metrics"]) == list(M.METRICS)
    te, tr = (df.split == "test").to_numpy(), (df.split == "train").to_numpy()
    y = df["union"].to_numpy()
    v = M.severity_axis(z[tr], y[tr])
    s = z[te] @ v
    assert res["metrics"]["spearman_rho"] == pytest.approx(stats.spearmanr(s, y[te]).statistic)
    assert res["metrics"]["kendall_tau"] == pytest.approx(stats.kendalltau(s, y[te]).statistic)
    assert res["metrics"]["poa_macro"] == pytest.approx(np.mean(list(brute_poa(s, y[te]).values())))
    assert res["metrics"]["pcr"] == pytest.approx(brute_pcr(z[te], y[te]))
    # probes: sklearn pipeline with the same settings
    from sklearn.linear_model import LogisticRegression
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import StandardScaler
    probe = res["settings"]["probe"]
    assert probe["contact_C"] in PR.PROBE_CS and probe["fall_C"] in PR.PROBE_CS    # chosen by grouped CV
    assert probe["contact_C"] == max(probe["contact_cv_auc"], key=lambda c: (probe["contact_cv_auc"][c], -c))
    pipe = make_pipeline(StandardScaler(), LogisticRegression(**{**PR.PROBE_SETTINGS, "C": probe["contact_C"]})
                         ).fit(z[tr], y[tr] > 0)
    cs = pipe.decision_function(z[te])
    assert res["metrics"]["contact_auc"] == pytest.approx(roc_auc_score(y[te] > 0, cs), abs=1e-6)
    assert res["metrics"]["contact_ap"] == pytest.approx(average_precision_score(y[te] > 0, cs), abs=1e-6)
    fall = df["fall"].to_numpy()
    pipe_f = make_pipeline(StandardScaler(), LogisticRegression(**{**PR.PROBE_SETTINGS, "C": probe["fall_C"]})
                           ).fit(z[tr], fall[tr])
    assert res["metrics"]["fall_auc"] == pytest.approx(
        roc_auc_score(fall[te], pipe_f.decision_function(z[te])), abs=1e-6)
    # the ordinal signal is there, category means are ordered, counts add up
    assert res["metrics"]["spearman_rho"] > 0.2 and res["metrics"]["poa_macro"] > 0.6
    cm = res["category_means"]
    assert cm["Supported"]["mean"] < cm["Trunk"]["mean"] < cm["Head"]["mean"]
    assert sum(c["n"] for c in cm.values()) == te.sum() == res["counts"]["test"]["windows"]
    assert res["counts"]["test"]["trajectories"] == df[te].traj_id.nunique()
    assert abs(res["poa_macro_sampled"] - res["metrics"]["poa_macro"]) < 0.03
    assert set(res["knn"]["diagonal"]) == set(M.CLASS_NAMES)
    import json
    json.dumps(res)  # serialisable as is


def test_bootstrap_ci_contains_point_and_is_reproducible():
    z, df = toy(seed=1)
    cfg = EvalConfig(bootstrap=80, poa_pairs=2000)
    a = P.evaluate(z, df, "union", cfg, seed=3, knn=False)
    b = P.evaluate(z, df, "union", cfg, seed=3, knn=False)
    c = P.evaluate(z, df, "union", cfg, seed=4, knn=False)
    assert a["ci"] == b["ci"] and a["metrics"] == b["metrics"]
    assert a["ci"] != c["ci"] and a["metrics"] == c["metrics"]  # seed moves only the resampling
    for name in M.METRICS:
        ci = a["ci"][name]
        assert ci["n_valid"] == 80
        assert ci["lo"] <= a["metrics"][name] <= ci["hi"], name
    for cname, d in a["category_means"].items():
        assert d["lo"] <= d["mean"] <= d["hi"], cname
    # no resamples: the bounds are NaN, the metrics are still there
    d = P.evaluate(z, df, "union", EvalConfig(bootstrap=0, poa_pairs=100), seed=0, knn=False)
    assert np.isnan(d["ci"]["pcr"]["lo"]) and d["ci"]["pcr"]["n_valid"] == 0
    assert d["metrics"] == a["metrics"]


def test_metric_errors_on_empty_or_single_class():
    with pytest.raises(MetricError, match="empty"):
        M.spearman_rho([], [])
    with pytest.raises(MetricError, match="single-class"):
        M.poa_macro([1.0, 2.0], [1, 1])
    with pytest.raises(MetricError, match="single-class"):
        M.pcr(np.zeros((3, 2)), [0, 0, 0])
    with pytest.raises(MetricError, match="single-class"):
        M.roc_auc([1, 1], [0.1, 0.2])
    with pytest.raises(MetricError, match="labels must be in"):
        M.kendall_tau_b([1.0, 2.0], [0, 3])
    z, df = toy()
    cfg = EvalConfig(bootstrap=5, poa_pairs=100)
    with pytest.raises(MetricError, match="split 'holdout' is empty"):
        P.evaluate(z, df, "union", cfg, 0, test_split="holdout")
    one = df.copy()
    one.loc[one.split == "test", "union"] = 0
    with pytest.raises(MetricError, match="single class"):
        P.evaluate(z, one, "union", cfg, 0)
    nohead = df.copy()
    nohead.loc[(nohead.split == "train") & (nohead.union == 2), "union"] = 1
    with pytest.raises(MetricError, match="no Head windows in the train split"):
        P.evaluate(z, nohead, "union", cfg, 0)
    nofall = df.copy()
    nofall.loc[nofall.split == "test", "fall"] = True
    with pytest.raises(MetricError, match="Fall Detection AUC"):
        P.evaluate(z, nofall, "union", cfg, 0)
    lax = P.evaluate(z, nofall, "union", cfg, 0, strict=False)
    assert np.isnan(lax["metrics"]["fall_auc"]) and "fall_auc" in lax["undefined"]
    assert np.isfinite(lax["metrics"]["spearman_rho"])
    with pytest.raises(MetricError, match="do not match"):
        P.evaluate(z[:-1], df, "union", cfg, 0)


def test_evaluate_accepts_csv_round_trip_and_whole_config(tmp_path):
    from pharl_lib.config import load_config

    z, df = toy(seed=2)
    p = tmp_path / "windows.csv"
    df.assign(fall=df.fall.map({True: "True", False: "False"})).to_csv(p, index=False)
    back = pd.read_csv(p, dtype={"fall": str})
    cfg = load_config("smoke")
    a = P.evaluate(z, back, "union", cfg, seed=0, knn=False)  # a whole Config: its evaluation section is used
    b = P.evaluate(z, df, "union", cfg.evaluation, seed=0, knn=False)
    assert a["metrics"] == b["metrics"] and a["settings"]["bootstrap"] == cfg.evaluation.bootstrap
    per_split = P.knn_by_split(z, df, "union", k=3, seed=0)
    assert set(per_split) == {"train", "val", "test"}
    bad = df.assign(union=df.union.astype(float))
    bad.loc[0, "union"] = np.nan
    with pytest.raises(MetricError, match="column 'union'"):
        P.evaluate(z, bad, "union", cfg, 0)


def test_same_trajectory_nn_rate_against_brute_force():
    from pharl_lib.evaluation.metrics import same_trajectory_nn_rate

    g = np.random.default_rng(3)
    emb = g.normal(size=(40, 5))
    traj = g.integers(0, 6, size=40)
    z = emb / np.linalg.norm(emb, axis=1, keepdims=True)
    want = np.mean([traj[max((j for j in range(40) if j != i), key=lambda j: z[i] @ z[j])] == traj[i]
                    for i in range(40)])
    assert same_trajectory_nn_rate(emb, traj) == pytest.approx(want)
    # two tight clusters, one per trajectory: every neighbour is a sibling
    pts = np.r_[np.tile([1.0, 0.0], (5, 1)), np.tile([0.0, 1.0], (5, 1))] + g.normal(scale=1e-3, size=(10, 2))
    assert same_trajectory_nn_rate(pts, [0] * 5 + [1] * 5) == 1.0


def test_probe_C_path_matches_independent_fits_per_C():
    """The warm-started regularisation path ranks C as cold, tightly converged fits per (fold, C) do."""
    from sklearn.linear_model import LogisticRegression
    from sklearn.model_selection import GroupKFold

    g = rng(3)
    groups = np.repeat(np.arange(30), 12)
    x = g.normal(size=(groups.size, 16)) + g.normal(size=(30, 16))[groups] * 0.8    # trajectory identity
    t = (x[:, 0] + 0.7 * g.normal(size=groups.size) > 0).astype(int)
    C, scores = PR.select_probe_C(x, t, groups)
    ref = {}
    for c in PR.PROBE_CS:
        aucs = []
        for a, b in GroupKFold(n_splits=PR.PROBE_FOLDS).split(x, t, groups):
            mu, sd = x[a].mean(0), x[a].std(0)
            m = LogisticRegression(**{**PR.PROBE_SETTINGS, "C": c}).fit((x[a] - mu) / sd, t[a])
            aucs.append(roc_auc_score(t[b], m.decision_function((x[b] - mu) / sd)))
        ref[c] = np.mean(aucs)
    assert set(scores) == set(ref)
    assert all(abs(scores[c] - ref[c]) < 2e-3 for c in ref)
    assert ref[C] >= max(ref.values()) - 2e-3     # the chosen C is (within the fits' tolerance) the best
