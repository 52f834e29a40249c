"""Results tables (CSV -> LaTeX / Markdown with best/second marks) and figures (PDF + PNG)."""
import copy
import json

import numpy as np
import pandas as pd
import pytest

from pharl_lib.evaluation import plots, tables
from pharl_lib.evaluation.metrics import METRICS
from pharl_lib.seeding import rng

PAPER_ROWS = [  # three rows of the paper's Table 2
    ("Vanilla", 0.2232, 0.6221, 0.4992, 0.7056, 0.7736, 1.0082, 0.1768),
    ("SimSiam", 0.0396, 0.5199, 0.3792, 0.5819, 0.5667, 1.0390, 0.0315),
    ("MGC", 0.2754, 0.6382, 0.6452, 0.7987, 0.8405, 1.0046, 0.2189),
    ("PHARL", 0.4800, 0.7983, 0.6484, 0.8223, 0.8996, 1.0126, 0.3850),
]


def paper_df():
    return pd.DataFrame(PAPER_ROWS, columns=["method", *METRICS])


def test_format_with_ci_and_std():
    assert tables.format_with_ci(0.48, 0.45, 0.51) == "0.4800 [0.4500, 0.5100]"
    assert tables.format_with_ci(0.48, float("nan"), 0.5) == "0.4800"
    assert tables.format_with_ci(float("nan"), 0.1, 0.2) == "n/a"
    assert tables.format_with_ci(1.0126, 1.0, 1.02, digits=2) == "1.01 [1.00, 1.02]"
    assert tables.format_with_std(0.5, 0.01) == "0.5000 ± 0.0100"


def test_marks_like_table2():
    marks = tables.rank_marks(paper_df())
    assert marks.loc[3, "spearman_rho"] == "best" and marks.loc[2, "spearman_rho"] == "second"
    assert marks.loc[1, "pcr"] == "best" and marks.loc[3, "pcr"] == "second"  # SimSiam best PCR, as in the paper
    assert (marks["method"] == "").all()
    assert (marks.loc[0] == "").all()  # Vanilla: never best or second
    tex = tables.render_latex(paper_df(), caption="Performance comparison.", midrule_before=["PHARL"])
    assert r"\textbf{0.4800}" in tex and r"\underline{0.2754}" in tex and r"\textbf{1.0390}" in tex
    assert r"\underline{1.0126}" in tex and "0.2232 &" in tex and r"\textbf{0.2232}" not in tex
    for piece in (r"\toprule", r"\midrule", r"\bottomrule", r"\multicolumn{2}{c}{Binary Contact}",
                  r"\cmidrule(lr){4-5}", r"\caption{Performance comparison.}"):
        assert piece in tex
    assert tex.count(r"\midrule") == 2  # header rule + the one above PHARL
    md = tables.render_markdown(paper_df())
    assert "| PHARL | **0.4800** |" in md and "<u>0.2754</u>" in md and "**1.0390**" in md


def test_directions_ties_and_ci_cells():
    df = pd.DataFrame({"method": ["a", "b", "c", "d"], "loss": [0.3, 0.1, 0.2, 0.1], "acc": [0.9, 0.8, 0.9, 0.7],
                       "note": ["x", "y", "z", "w"]})
    m = tables.rank_marks(df, best={"loss": "min", "acc": "max"})
    assert list(m["loss"]) == ["", "best", "second", "best"]  # tie shares bold
    assert list(m["acc"]) == ["best", "second", "best", ""]
    assert (m["note"] == "").all()
    m2 = tables.rank_marks(df, best="min")
    assert list(m2["acc"]) == ["", "second", "", "best"]
    # values compared as displayed
    m3 = tables.rank_marks(pd.DataFrame({"k": ["a", "b", "c"], "v": [0.50001, 0.50002, 0.4]}), digits=4)
    assert list(m3["v"]) == ["best", "best", "second"]
    with pytest.raises(ValueError, match="direction"):
        tables.rank_marks(df, best={"loss": "up"})
    ci = pd.DataFrame({"method": ["a", "b"], "pcr": [1.01, 1.02], "pcr_lo": [1.0, 1.01], "pcr_hi": [1.02, 1.03]})
    tex = tables.render_latex(ci, float_env=False)
    assert r"\textbf{1.0200 [1.0100, 1.0300]}" in tex and r"\underline{1.0100 [1.0000, 1.0200]}" in tex
    assert "pcr\\_lo" not in tex and r"\begin{table}" not in tex
    agg = tables.aggregate_seeds(pd.DataFrame({"method": ["p", "p", "v"], "pcr": [1.0, 1.2, 0.9]}))
    assert agg["pcr"].tolist() == pytest.approx([1.1, 0.9]) and np.isnan(agg["pcr_std"].iloc[1])
    md = tables.render_markdown(agg)
    assert "1.1000 ± 0.1414" in md and "<u>0.9000</u> |" in md   # one seed: no spread is claimed


def test_write_table_csv_is_canonical(artifacts, tmp_path):
    files = tables.write_table(paper_df(), "table2", caption="Performance comparison (50% split & more).")
    for key in ("csv", "tex", "md"):
        assert files[key].exists() and files[key].parent == tmp_path / "figures"
    back = pd.read_csv(files["csv"])
    pd.testing.assert_frame_equal(back, paper_df())
    tex = files["tex"].read_text()
    assert tex.startswith("% generated from table2.csv") and r"\label{tab:table2}" in tex
    assert r"50\% split \& more" in tex
    assert str(tmp_path) not in tex + files["md"].read_text() and str(tmp_path) not in repr(files)
    with pytest.raises(ValueError):
        tables.write_table(paper_df(), "../escape")


def test_results_table_from_evaluate_shape(smoke_run):
    res = smoke_run.metrics["best"]["union"]["test"]     # what evaluate() wrote for a real run (tests/conftest.py)
    df = tables.results_table({"PHARL": res, "Vanilla": res}, with_ci=True)
    assert list(df["method"]) == ["PHARL", "Vanilla"] and df["pcr_lo"].tolist() == [res["ci"]["pcr"]["lo"]] * 2
    assert df[list(METRICS)].iloc[0].tolist() == [res["metrics"][m] for m in METRICS]
    rho, ci = res["metrics"]["spearman_rho"], res["ci"]["spearman_rho"]
    assert tables.format_with_ci(rho, ci["lo"], ci["hi"]) in tables.render_markdown(df)


def _check_saved(folder, name):
    pdf, png = folder / f"{name}.pdf", folder / f"{name}.png"
    assert pdf.read_bytes()[:4] == b"%PDF", name
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name


def test_plots_write_pdf_and_png(smoke_run, tmp_path, monkeypatch):
    """Toy scores, and the files a real run wrote (the session's smoke run): its evaluation's class means
    and k-NN result, its trainer log, a trajectory's contact records and labelled windows."""
    import matplotlib.pyplot as plt

    from pharl_lib import pipeline
    from pharl_lib.evaluation.plots.training import read_jsonl

    monkeypatch.setenv("PHARL_FIGURES", str(tmp_path / "figures"))
    out = tmp_path / "figures"
    g = rng(0, "plots")
    s = g.normal(size=120)
    y = np.r_[np.zeros(60, int), np.ones(40, int), np.full(20, 2)]
    plots.plot_severity_kde(s + 0.5 * y, y, name="kde", title="toy")
    res = smoke_run.metrics["best"]["union"]
    plots.plot_category_means({"world": res["world"]["category_means"], "test": res["test"]["category_means"]},
                              name="means")
    plots.plot_knn_consistency({"PHARL": res["test"]["knn"]}, name="knn")
    log = smoke_run.run_dir / "log.jsonl"              # a start line, then one line per epoch
    fig = plots.plot_loss_curves(log, name="loss")
    trainer_log = read_jsonl(log)
    epochs = [r for r in trainer_log if "event" not in r]
    keys = plots.loss_keys(epochs)
    assert {"loss", "motion", "physics", "val_loss", "val_motion", "val_physics"} <= set(keys)
    labels = [line.get_label() for ax in fig.axes[:2] for line in ax.lines if line.get_linestyle() != "--"]
    assert labels == [k for k in keys if not k.startswith("val")] + [k for k in keys if k.startswith("val")]
    chance = [line.get_label() for ax in fig.axes[:2] for line in ax.lines if line.get_linestyle() == "--"]
    assert chance == ["physics at chance", "val_physics at chance"]   # PHARL logs L_physics' chance value
    trainer_log.append({"event": "resume", "epoch": len(epochs), "step": epochs[-1]["step"]})
    fig = plots.plot_loss_curves(trainer_log, name="loss_trainer")
    assert list(fig.axes[0].lines[0].get_xdata()) == [r["epoch"] for r in epochs]  # the resume line adds no epoch
    plots.plot_confusion([[50, 3, 1], [4, 20, 2], [0, 1, 9]], name="confusion")
    index = pipeline.benchmark(smoke_run.cfg, progress=False)
    lab = pipeline.labels(smoke_run.cfg, index, progress=False)
    row = index[index.fall.astype(bool)].iloc[0]
    recs = pipeline.read_contacts(pipeline.contacts_dir(smoke_run.cfg, index), [row.traj_id])[row.traj_id]["records"]
    w = lab[lab.traj_id == row.traj_id]
    assert recs and {"source", "group", "body", "t_start", "t_end", "impulse"} <= set(recs[0])
    fall = None if pd.isna(row.fall_start) else (row.fall_start / row.fps, row.fall_end / row.fps)
    plots.plot_contact_timeline(recs, w, fall_interval=fall, name="timeline")
    for name in ("kde", "means", "knn", "loss", "loss_trainer", "confusion", "timeline"):
        _check_saved(out, name)
    # save_figure: both formats, relative repr, byte-identical PDF on a second save
    fig = plots.plot_severity_kde(s, y)
    saved = plots.save_figure(fig, "again")
    first = (out / "again.pdf").read_bytes()
    plots.save_figure(fig, "again", close=True)
    assert (out / "again.pdf").read_bytes() == first
    assert [p.suffix for p in saved] == [".pdf", ".png"] and str(tmp_path) not in repr(saved)
    with pytest.raises(ValueError):
        plots.save_figure(fig, "sub/dir")
    plt.close("all")


def test_loss_log_errors_name_the_line(tmp_path):
    bad = tmp_path / "log.jsonl"
    bad.write_text('{"epoch": 0, "loss": 1}\nnot json\n')
    with pytest.raises(ValueError, match="log.jsonl:2"):
        plots.plot_loss_curves(bad)


def _with_rho(metrics, rho):
    """A copy of a real run's ``metrics.json`` (the session's smoke run) whose world metrics all read ``rho``."""
    m = copy.deepcopy(metrics)
    m["best"]["union"]["world"]["metrics"] = {k: rho for k in m["best"]["union"]["world"]["metrics"]}
    return m


def test_seed_table_means_over_seeds_and_never_ranks_the_seed_count(smoke_run):
    m = smoke_run.metrics
    results = {"pharl": {0: _with_rho(m, 0.2), 1: _with_rho(m, 0.4)}, "vanilla": {0: _with_rho(m, 0.1)}}
    t = tables.seed_table(results, "world")
    assert list(t.method) == ["pharl", "vanilla"] and list(t.seeds) == [2, 1]
    assert t.spearman_rho.tolist() == pytest.approx([0.3, 0.1])
    assert t.spearman_rho_std.iloc[0] == pytest.approx(np.std([0.2, 0.4], ddof=1))
    assert (tables.rank_marks(t)["seeds"] == "").all()
    assert tables.seed_table(results, "holdout").empty         # a split no run has: no rows, not an error
    rho = m["best"]["union"]["test"]["metrics"]["spearman_rho"]
    assert tables.seed_table(results, "test").spearman_rho.iloc[0] == pytest.approx(rho, nan_ok=True)


def test_paired_deltas_plot(artifacts, tmp_path):
    rows = [{"split": sp, "target": "union", "other": o, "metric": m, "delta": d, "lo": d - 0.1, "hi": d + 0.1}
            for sp in ("world", "test") for o, d in (("vanilla", 0.2), ("bt", -0.05))
            for m in ("spearman_rho", "poa_macro")]
    plots.plot_paired_deltas(pd.DataFrame(rows), name="deltas")
    assert (tmp_path / "figures" / "deltas.png").stat().st_size > 0 and (tmp_path / "figures" / "deltas.pdf").exists()


def test_paper_tables_are_the_published_rows():
    from pharl_lib.evaluation.paper_tables import paper_table2, paper_table3

    t2, t3 = paper_table2().set_index("method"), paper_table3().set_index("variant")
    assert list(t2.index) == ["vanilla", "hnm", "bt", "simsiam", "cd", "mgc", "pharl"]
    assert list(t2.columns) == list(METRICS) and list(t3.columns) == list(METRICS)
    for row in PAPER_ROWS:                                  # the rows typed independently above
        assert t2.loc[row[0].lower()].tolist() == pytest.approx(list(row[1:]))
    assert t3.loc["full PHARL"].tolist() == t2.loc["pharl"].tolist()


def test_direction_check_reads_the_interval_against_the_papers_sign():
    from pharl_lib.evaluation.paper_tables import TABLE3_METHODS, direction_check, paper_deltas, paper_table3

    p = paper_deltas(paper_table3(), "variant", "full PHARL")
    assert set(p.variant) == set(TABLE3_METHODS) - {"full PHARL"} and len(p) == 4 * len(METRICS)
    rho = p[(p.variant == "window only") & (p.metric == "spearman_rho")].paper_delta.item()
    assert rho == pytest.approx(0.3756 - 0.4800)          # the paper: window-only loses rho ...
    auc = p[(p.variant == "window only") & (p.metric == "contact_auc")].paper_delta.item()
    assert auc == pytest.approx(0.8339 - 0.8223)          # ... and gains contact AUC
    ours = pd.DataFrame({"variant": ["window only"] * 3, "metric": ["spearman_rho", "contact_auc", "poa_macro"],
                         "delta": [-0.05, -0.02, 0.01], "lo": [-0.08, -0.03, -0.01], "hi": [-0.01, -0.01, 0.03]})
    v = direction_check(ours, p, "variant").set_index("metric").verdict
    assert v.to_dict() == {"spearman_rho": "holds", "contact_auc": "reversed", "poa_macro": "undecided"}


def test_pick_trajectory_prefers_the_most_severe_simfall_test_fall():
    from pharl_lib.pipeline import pick_trajectory

    index = pd.DataFrame({"traj_id": ["r1", "s1", "s2", "s3"], "dataset": ["le2i", "simfall", "simfall", "simfall"]})
    lab = pd.DataFrame({"traj_id": ["r1", "s1", "s2", "s2", "s3"], "split": ["test", "test", "test", "test", "train"],
                        "fall": [True, True, True, False, True], "union": [2, 1, 0, 0, 2], "gt_union": [2, 1, 2, 0, 2]})
    assert pick_trajectory(index, lab) == "s2"               # real r1 and train-split s3 are not picked
    assert pick_trajectory(index, lab.assign(fall=False)) == "r1"   # no fall anywhere: the first trajectory


def test_saved_files_get_the_mode_of_a_plain_open(tmp_path):
    import os

    from pharl_lib import paths

    with paths.atomic_path(tmp_path / "t.csv") as tmp:
        tmp.write_text("a\n")
    with open(tmp_path / "plain.csv", "w") as fh:
        fh.write("a\n")
    assert (tmp_path / "t.csv").stat().st_mode & 0o777 == (tmp_path / "plain.csv").stat().st_mode & 0o777
    assert not [f for f in os.listdir(tmp_path) if f.endswith(".tmp")]


def _one_trajectory_head(seed):
    """Windows whose test split holds Head in one trajectory only (7 of its 9 windows): every bootstrap
    resample that draws that trajectory gives the same Head mean, so Head's interval is one value."""
    g = rng(seed, "degenerate-interval")
    rows = []
    for t in range(12):
        split = "train" if t < 6 else "test"
        lab = t % 3 if split == "train" else (2 if t == 6 else t % 2)
        rows += [{"window_id": len(rows), "traj_id": f"t{t:02d}", "split": split, "fall": bool(t % 2),
                  "union": lab if w >= 2 else 0} for w in range(9)]
    df = pd.DataFrame(rows)
    z = g.normal(size=(len(df), 4)) + df["union"].to_numpy()[:, None] * np.eye(4)[0]   # (N, 4)
    return z, df


def test_category_means_plot_a_degenerate_interval_beside_its_mean(tmp_path, monkeypatch):
    """A real degenerate interval (evaluate's bootstrap) lies an ulp beside the sample mean, which sums in
    another order; the plot draws it as a zero-length bar instead of raising on a negative one."""
    from pharl_lib.evaluation.protocol import evaluate

    monkeypatch.setenv("PHARL_FIGURES", str(tmp_path))
    for seed in range(100):   # which side the ulp falls on depends on the BLAS: take the first that misses
        z, df = _one_trajectory_head(seed)
        means = evaluate(z, df, "union", {"bootstrap": 20, "poa_pairs": 200}, seed=0, strict=False,
                         knn=False)["category_means"]
        head = means["Head"]
        if head["lo"] == head["hi"] != head["mean"]:
            break
    else:
        pytest.fail("no seed gave a degenerate Head interval beside its mean")
    assert min(head["mean"] - head["lo"], head["hi"] - head["mean"]) < 0      # what matplotlib refused
    plots.plot_category_means({"degenerate": means}, name="means_degenerate")
    _check_saved(tmp_path, "means_degenerate")
    from pharl_lib.evaluation.plots.results import interval_errors

    err = interval_errors([head["mean"]], [head["lo"]], [head["hi"]])[:, 0]   # (down, up)
    assert err.min() == 0 and err.max() == abs(head["lo"] - head["mean"])   # the bar spans the interval
    np.testing.assert_allclose(interval_errors([0.5], [0.4], [0.7]), [[0.1], [0.2]])   # others as before
