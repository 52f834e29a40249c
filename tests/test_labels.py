"""Window-label rules (paper §3.4, docs/design.md §8) on hand-built descriptor sets."""
import numpy as np
import pandas as pd
import pytest

from pharl_lib.physics import labels as L

FPS = 10.0


def rec(group, t_s, t_e, impulse, source="window", bf=None, impact=None):
    return {"source": source, "boundary_frame": bf, "group": group, "body": group, "t_start": t_s, "t_end": t_e,
            "impulse": impulse, "impact_impulse": impulse if impact is None else impact,
            "approach_speed": 1.0, "peak_force": 100.0}


def windows(traj="a", n=5, length=10, stride=5, fall=True):
    rows = []
    for k in range(n):
        t0 = k * stride
        rows.append({"window_id": f"{traj}-{k}", "traj_id": traj, "t0": t0, "t1": t0 + length,
                     "start_s": t0 / FPS, "end_s": (t0 + length) / FPS, "split": "train", "fall": fall})
    return pd.DataFrame(rows)


def test_overlap_rule_is_half_open():
    w = windows(n=1)  # [0, 1) s
    for (ts, te), expect in [((0.9, 1.2), 2), ((1.0, 1.2), 0), ((-0.5, 0.0), 0), ((-0.5, 0.01), 2)]:
        out = L.window_labels(w, {"a": [rec("head", ts, te, 5.0)]})
        assert out["window"].iloc[0] == expect, (ts, te)


def test_hierarchy_head_over_trunk_over_supported():
    w = windows(n=1)
    assert L.window_labels(w, {"a": [rec("trunk", .2, .4, 50), rec("head", .3, .5, 1)]})["window"][0] == L.HEAD
    assert L.window_labels(w, {"a": [rec("trunk", .2, .4, 50), rec("arm", .3, .5, 90)]})["window"][0] == L.TRUNK
    assert L.window_labels(w, {"a": [rec("arm", .2, .4, 50), rec("leg", .3, .5, 90)]})["window"][0] == L.SUPPORTED
    assert L.window_labels(w, {"a": []})["window"][0] == L.SUPPORTED


def test_no_fall_video_is_supported_in_every_mode():
    w = windows(n=2, fall=False)
    out = L.window_labels(w, {"a": [rec("head", 0, 2, 40), rec("head", 1.0, 1.2, 9, "continuation", 10)]})
    for m in L.MODES:
        assert (out[m] == 0).all()


def test_boundary_completion_uses_continuation_at_t1():
    w = windows(n=3)  # t1 = 10, 15, 20
    recs = [rec("head", 1.05, 1.2, 8.0, "continuation", bf=10), rec("trunk", 1.6, 1.8, 30.0, "continuation", bf=15)]
    out = L.window_labels(w, {"a": {"records": recs, "meta": {"boundary_frames": [10, 15, 20]}}})
    assert out["window"].tolist() == [0, 0, 0]
    assert out["continuation"].tolist() == [2, 1, 0]
    assert out["union"].tolist() == [2, 1, 0]
    assert (out["label_flag"] == "").all()


def test_boundary_nearest_when_exact_missing():
    w = windows(n=1)  # t1 = 10
    recs = [rec("head", 1.1, 1.2, 8.0, "continuation", bf=11)]
    # boundaries known from the run metadata: the nearest one is used and flagged
    out = L.window_labels(w, {"a": {"records": recs, "meta": {"boundary_frames": [11, 30]}}})
    assert out["continuation"][0] == 2 and out["label_flag"][0] == "boundary_nearest:11"
    # boundaries unknown: only exact matches are trusted
    out = L.window_labels(w, {"a": recs})
    assert out["continuation"][0] == 0 and "no_continuation" in out["label_flag"][0]
    # a continuation that left no record (no contact) is not replaced by its neighbour's
    out = L.window_labels(w, {"a": {"records": recs, "meta": {"boundary_frames": [10, 11]}}})
    assert out["continuation"][0] == 0 and out["label_flag"][0] == ""


def test_all_four_modes_on_a_fall():
    # windows [0,1) [0.5,1.5) [1,2) [1.5,2.5) [2,3); trunk impact at 1.55-2.5 s, head at 1.7-2.2 s;
    # continuation from t1 = 15 (1.5 s) sees the trunk impact coming.
    w = windows(n=5)
    recs = [rec("leg", 0.0, 3.0, 500.0), rec("trunk", 1.55, 2.5, 200.0), rec("head", 1.7, 2.2, 40.0),
            rec("trunk", 1.52, 1.9, 60.0, "continuation", bf=15), rec("head", 1.75, 2.0, 30.0, "continuation", bf=20)]
    out = L.window_labels(w, {"a": {"records": recs, "meta": {"boundary_frames": [10, 15, 20, 25, 30]}}})
    assert out["window"].tolist() == [0, 0, 2, 2, 2]
    assert out["continuation"].tolist() == [0, 1, 2, 0, 0]
    assert out["union"].tolist() == [0, 1, 2, 2, 2]
    assert out["trajectory"].tolist() == [2] * 5
    # the reference path agrees
    for i, r in out.iterrows():
        for m in ("union", "window", "continuation", "trajectory"):
            assert L.label_window(recs, r.start_s, r.end_s, r.t1, True, m) == r[m]


def test_threshold_strictly_greater():
    w = windows(n=1)
    c = {"a": [rec("head", .1, .2, 0.0), rec("trunk", .1, .2, 5.0)]}
    assert L.window_labels(w, c, threshold=0.0)["window"][0] == L.TRUNK   # 0.0 impulse does not survive 0.0
    assert L.window_labels(w, c, threshold=5.0)["window"][0] == L.SUPPORTED  # 5.0 is not > 5.0
    assert L.window_labels(w, c, threshold=4.99)["window"][0] == L.TRUNK
    c2 = {"a": [rec("head", .1, .2, 3.0), rec("trunk", .1, .2, 30.0)]}
    assert L.window_labels(w, c2, threshold={"head": 5.0, "trunk": 20.0})["window"][0] == L.TRUNK
    assert L.window_labels(w, c2, threshold={"head": 2.0, "trunk": 20.0})["window"][0] == L.HEAD
    # impact impulse as the filtered quantity
    c3 = {"a": [rec("head", .1, .9, 50.0, impact=1.0)]}
    assert L.window_labels(w, c3, threshold=5.0, impulse_key="impact_impulse")["window"][0] == L.SUPPORTED
    with pytest.raises(ValueError):
        L.window_labels(w, c, threshold=-1.0)


def test_per_group_max_across_sources():
    # a weak in-window head touch and a strong continuation head impact: the max survives the filter
    w = windows(n=1)
    recs = [rec("head", .8, .95, 2.0), rec("head", 1.0, 1.3, 12.0, "continuation", 10)]
    c = {"a": {"records": recs, "meta": {"boundary_frames": [10]}}}
    assert L.window_labels(w, c, threshold=10.0)["union"][0] == L.HEAD
    assert L.window_labels(w, c, threshold=10.0)["window"][0] == L.SUPPORTED
    ev = L.evidence_table(w, c)
    assert ev["union_head"][0] == 12.0 and ev["window_head"][0] == 2.0


def test_flags_missing_and_failed():
    w = pd.concat([windows("a", n=2), windows("b", n=1)], ignore_index=True)
    c = {"a": {"records": [], "meta": {"boundary_frames": [10, 15]},
               "flags": [{"boundary_frame": 15, "reason": "diverged"}]}}
    out = L.window_labels(w, c)
    assert out["label_flag"].tolist() == ["", "continuation_failed:15", "no_contacts"]
    assert (out[list(L.MODES)] == 0).all().all()


def test_gt_prefix_and_determinism():
    w = windows(n=5)
    c = {"a": [rec("trunk", 1.55, 2.5, 200.0)]}
    a = L.window_labels(w, c, prefix="gt_")
    b = L.window_labels(w, c, prefix="gt_")
    assert {"gt_union", "gt_window", "gt_continuation", "gt_trajectory", "gt_label_flag"} <= set(a.columns)
    pd.testing.assert_frame_equal(a, b)
    assert a["gt_union"].dtype == np.int64


def test_calibrate_threshold_recovers_separating_value():
    # weak static head touches (~3 N·s) in some windows, real head impacts (~40 N·s) in others
    g = np.random.default_rng(0)  # local generator for test data only
    rows, cont, gt = [], {}, []
    for k in range(40):
        tid = f"t{k}"
        w = windows(tid, n=1)
        strong = k % 2 == 0
        imp = float(g.uniform(30, 50) if strong else g.uniform(1, 4))
        cont[tid] = [rec("head", .2, .4, imp)]
        rows.append(w)
        gt.append(2 if strong else 0)
    df = pd.concat(rows, ignore_index=True)
    df["gt_window"] = gt
    res = L.calibrate_threshold(df, cont, "gt_window", mode="window", impulse_keys=("impulse",))
    assert 4.0 <= res["threshold"]["head"] < 30.0
    assert res["score"] == pytest.approx(1.0) and res["score"] > res["baseline_score"]
    res_g = L.calibrate_threshold(df, cont, "gt_window", mode="window", per_group=False)
    assert 4.0 <= res_g["threshold"] < 30.0
    lab = L.window_labels(df, cont, threshold=res["threshold"], impulse_key=res["impulse_key"])
    assert (lab["window"].to_numpy() == np.array(gt)).all()
    with pytest.raises(ValueError):
        L.calibrate_threshold(df, cont, "gt_window", split="test")


def test_perturbed_runs_majority():
    w = windows(n=1)
    recs = [dict(rec("head", .2, .4, 5.0), run=0), dict(rec("head", .2, .4, 5.0), run=1),
            dict(rec("trunk", .2, .4, 5.0), run=2), dict(rec("trunk", .2, .4, 5.0), run=3),
            dict(rec("trunk", .2, .4, 5.0), run=4)]
    assert L.window_labels(w, {"a": recs})["window"][0] == L.TRUNK       # 3 of 5 runs say Trunk
    assert L.window_labels(w, {"a": recs[:4]})["window"][0] == L.HEAD    # 2 : 2 tie -> the nominal run's
    assert L._majority(np.array([[0], [1], [2]]))[0] == 0                # all tied -> nominal
    assert L._majority(np.array([[0], [1], [1], [2], [2]]))[0] == 2      # tie 1 vs 2 without nominal -> severe


def test_fidelity_agreement_and_table():
    from pharl_lib.physics import fidelity as F

    a = F.agreement([0, 0, 1, 2, 2], [0, 1, 1, 2, 2])
    assert a["confusion"].tolist() == [[1, 1, 0], [0, 1, 0], [0, 0, 2]]
    assert a["accuracy"] == pytest.approx(0.8) and 0 < a["kappa"] < 1 and 0 < a["macro_f1"] < 1
    assert F.agreement([0, 0], [0, 0])["kappa"] == 1.0
    df = pd.DataFrame({"union": [0, 2, 2, 1], "gt_union": [0, 2, 1, 1], "window": [0, 0, 0, 0],
                       "gt_window": [0, 0, 0, 0], "dataset": ["x", "x", "y", "y"], "label_flag": ["", "", "", "f"]})
    t = F.fidelity_table(df, modes=("union", "window"), by="dataset")
    assert set(t["group"]) == {"all", "x", "y"}
    row = t[(t["mode"] == "union") & (t["group"] == "all")].iloc[0]
    assert row["n"] == 4 and row["accuracy"] == pytest.approx(0.75) and row["cm_21"] == 0 and row["cm_12"] == 1
    assert F.fidelity_table(df, modes=("union",), drop_flagged=True)["n"].iloc[0] == 3


def test_ideal_continuations_complete_ground_truth():
    recs = [rec("trunk", 1.55, 2.5, 200.0)]
    ic = L.ideal_continuations(recs, [10, 15, 20, 30], FPS, 0.5)
    assert [r["boundary_frame"] for r in ic] == [15, 20]  # [1.0, 1.5) and [3.0, 3.5) miss the impact
    w = windows(n=3)
    out = L.window_labels(w, {"a": {"records": recs + ic, "meta": {"boundary_frames": [10, 15, 20]}}})
    assert out["continuation"].tolist() == [0, 1, 1] and out["union"].tolist() == [0, 1, 1]
