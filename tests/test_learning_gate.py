"""pharl_lib.evaluation.gate: the learning gate of notebook 03 (supervised - random must lie above 0)."""
import numpy as np
import pandas as pd
import pytest

from pharl_lib.evaluation import gate, tables

COLUMNS = ["split", "target", "method", "other", "metric", "a_mean", "a_sd", "b_mean", "b_sd", "delta", "lo",
           "hi", "p_le_0"]


def _rows(sup_rho=(0.05, 0.01, 0.09), extra=()):
    """paired_table-shaped rows: (delta, lo, hi) per comparison on the world split (plus a test row)."""
    spec = [("world", "union", "supervised", "random", "spearman_rho", sup_rho),
            ("world", "union", "supervised", "random", "poa_macro", (0.02, -0.01, 0.05)),
            ("world", "union", "pharl", "random", "spearman_rho", (-0.04, -0.08, -0.01)),
            ("world", "union", "pharl", "random", "poa_macro", (0.0, -0.02, 0.02)),
            ("world", "gt_union", "supervised", "random", "spearman_rho", (0.10, 0.05, 0.15)),
            ("world", "gt_union", "supervised", "random", "poa_macro", (0.03, 0.01, 0.05)),
            ("test", "union", "supervised", "random", "spearman_rho", (-0.2, -0.3, -0.1)),
            *extra]
    rows = [{"split": sp, "target": t, "method": a, "other": b, "metric": m, "a_mean": 0.3, "a_sd": 0.01,
             "b_mean": 0.3 - d, "b_sd": 0.01, "delta": d, "lo": lo, "hi": hi, "p_le_0": 0.5}
            for sp, t, a, b, m, (d, lo, hi) in spec]
    return pd.DataFrame(rows, columns=COLUMNS)


def test_pairs_put_supervised_and_pharl_first_then_the_versus_pairs():
    methods = ["pharl", "vanilla", "random", "supervised", "pharl-gt", "vanilla-var"]
    a, b = gate.pairs(methods)
    assert list(zip(a, b)) == [("supervised", "random"), ("pharl", "random"), ("vanilla", "random"),
                               ("pharl-gt", "random"), ("vanilla-var", "random"),
                               ("pharl", "vanilla"), ("pharl", "vanilla-var")]
    a, b = gate.pairs(["pharl", "vanilla", "random"])            # no vanilla-var: its pair is left out
    assert list(zip(a, b)) == [("pharl", "random"), ("vanilla", "random"), ("pharl", "vanilla")]
    assert gate.pairs(["pharl", "vanilla"]) == ([], [])         # nothing to gate without random


def test_passes_when_the_interval_lies_above_zero():
    ok, msg = gate.verdict(_rows())
    assert ok
    assert "passed" in msg and "+0.050" in msg and "[+0.010, +0.090]" in msg


@pytest.mark.parametrize("ci", [(0.02, -0.01, 0.05), (-0.05, -0.09, -0.01), (0.05, 0.0, 0.09),
                                (np.nan, np.nan, np.nan)])
def test_fails_when_the_interval_holds_zero_or_lies_below_it(ci):
    ok, msg = gate.verdict(_rows(sup_rho=ci))
    assert not ok
    assert "failed" in msg and "nothing downstream is worth reading" in msg and "95 % interval" in msg
    if np.isfinite(ci[1]):
        assert f"[{ci[1]:+.3f}, {ci[2]:+.3f}]" in msg


def test_only_the_world_split_and_union_target_decide():
    # a test-split row below 0 and a gt_union row above 0 do not change the union verdict on the world
    assert gate.verdict(_rows())[0]
    assert not gate.verdict(_rows(sup_rho=(0.0, -0.1, 0.1)))[0]
    assert gate.verdict(_rows(sup_rho=(0.0, -0.1, 0.1)), target="gt_union")[0]


def test_a_missing_comparison_fails_with_a_message():
    rows = _rows()
    ok, msg = gate.verdict(rows[rows.method != "supervised"])
    assert not ok and "0 rows" in msg and "nothing downstream" in msg
    with pytest.raises(ValueError, match="lack the columns"):
        gate.verdict(rows.drop(columns="lo"))


def test_gate_table_and_decisive_rows():
    t = gate.gate_table(_rows())
    assert list(t[["target", "method", "other"]].itertuples(index=False, name=None)) == [
        ("union", "supervised", "random"), ("union", "pharl", "random"), ("gt_union", "supervised", "random")]
    assert list(t.spearman_rho_excludes_0) == ["above 0", "below 0", "above 0"]
    assert list(t.poa_macro_excludes_0) == ["no", "no", "above 0"]
    assert t.loc[0, "spearman_rho"] == 0.05 and t.loc[0, "spearman_rho_lo"] == 0.01
    d = gate.decisive(_rows())
    assert set(d.split) == {"world"} and len(d) == 4
    assert set(zip(d.target, d.method, d.metric)) == {("union", "supervised", "spearman_rho"),
                                                      ("union", "pharl", "spearman_rho"),
                                                      ("gt_union", "supervised", "spearman_rho"),
                                                      ("gt_union", "supervised", "poa_macro")}


def test_gate_table_renders_with_the_table_writer(tmp_path):
    t = gate.gate_table(_rows())
    files = tables.write_table(t, "03_learning_gate", best={}, md_labels=gate.MD_LABELS,
                               column_labels=gate.TEX_LABELS, out_dir=tmp_path)
    md = files["md"].read_text()
    assert "Δρ excludes 0" in md and "0.0500 [0.0100, 0.0900]" in md
    assert r"\(\Delta\rho\)" in files["tex"].read_text()
