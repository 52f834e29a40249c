"""Write the numbered notebooks' cells (inputs only) from the sources below.

The notebooks in ``notebooks/`` are the product and hold the outputs of the last ``make paper`` run;
this script is how their inputs are kept tidy and reviewable. Re-running it drops the outputs, so run
``make paper`` afterwards. Usage: ``python tools/build_notebooks.py [01 02 ...]``.
"""
from __future__ import annotations

import sys
from pathlib import Path

import nbformat

NB_DIR = Path(__file__).resolve().parent.parent / "notebooks"

SETUP = '''\
import pandas as pd
from IPython.display import Markdown, display

from pharl_lib import load_config, pipeline
from pharl_lib.provenance import run_note

cfg = load_config(profile, {"data": {"datasets": [d for d in datasets.split(",") if d]}})
run_note(cfg);'''

PARAMS = '''\
profile = "cpu"          # smoke | cpu | paper (PHARL_PROFILE overrides)
datasets = "simfall"     # comma-separated: simfall,le2i,urfd,caucafall,gmdcsa24'''


def md(text: str):
    return nbformat.v4.new_markdown_cell(text.strip())


def code(text: str, tags: list[str] | None = None):
    cell = nbformat.v4.new_code_cell(text.strip())
    if tags:
        cell.metadata["tags"] = tags
    return cell


def params(extra: str = ""):
    return code(PARAMS + ("\n" + extra.strip() if extra else ""), tags=["parameters"])


NOTEBOOKS: dict[str, list] = {}

NOTEBOOKS["03_training"] = [
    md("""
# 03 · Training PHARL and the evaluation suite

This notebook trains the PHARL encoder (paper §3.3, Eq. 3-7: the masked trajectory loss, the
exact-class physics loss and the variance term) on the benchmark's windows, and judges it only post
hoc with the seven metrics of §4.2. Beside it, the same encoder trained with $\\mathcal{L}_{motion}$
alone (`vanilla`: no mask, no physics term, plain sampler), the paper's physics-free baseline with the
same architecture. Runs are cached under `artifacts/runs/`, so re-running the notebook only re-reads them.
"""),
    params('methods = "pharl,vanilla"   # methods to train and compare'),
    code(SETUP + '''
from pharl_lib.evaluation import plots, tables
from pharl_lib.evaluation.metrics import CLASS_NAMES, METRICS, METRIC_LABELS

method_list = [m for m in methods.split(",") if m]
seeds = list(cfg.train.seeds)
mode = cfg.train.label_mode'''),
    md("""
## Training data: windows and their physics labels

The encoder sees only RGB clips; the physics labels (mode `union`, paper §3.4) shape which windows are
positives and which negatives are masked. Counts of windows per split and class:
"""),
    code('''
lab = pipeline.labels(cfg)
pd.crosstab(lab["split"], lab[mode].map(dict(enumerate(CLASS_NAMES)))).reindex(["train", "val", "test"])'''),
    md("""
## Train

One run per method and seed (AdamW at 1e-4, the profile's epochs; best checkpoint by validation loss
and the final one are both kept).
"""),
    code('''
results = {m: {s: pipeline.train(cfg, m, s, progress=False) for s in seeds} for m in method_list}
pd.DataFrame([{"method": m, "seed": s, "epochs": r["train"].get("epochs_done", r["train"].get("epochs")),
               "best epoch": r["train"].get("best_epoch"), "minutes": round(r["seconds"] / 60, 1)}
              for m, rs in results.items() for s, r in rs.items()])'''),
    md("""
## Loss terms and validation loss per epoch

PHARL, first seed. Left: the training objective and its terms; right: validation loss (bank frozen,
full $\\lambda_{phys}$), which selects the best checkpoint.
"""),
    code('''
plots.plot_loss_curves(pipeline.run_dir(cfg, method_list[0], seeds[0]) / "log.jsonl", name="03_loss_curves");'''),
    md("""
## The seven metrics on the test split

Mean ± standard deviation over seeds, for the best-by-validation and the final checkpoint. Spearman ρ
and POA (macro, exact over all cross-class pairs) are the paper's primary evidence of zero-shot
ordinality; the probes are logistic regressions fitted on train-split embeddings.
"""),
    code('''
rows = []
for ckpt in ("best", "final"):
    for m, rs in results.items():
        for s, r in rs.items():
            rows.append({"method": f"{m} ({ckpt})", **{k: r[ckpt]["test"]["metrics"][k] for k in METRICS}})
summary = tables.aggregate_seeds(pd.DataFrame(rows))
tables.write_table(summary, "03_pharl_vs_motion", caption="PHARL against L_motion alone (test split, mean ± sd over seeds).")
display(Markdown(tables.render_markdown(summary)))'''),
    md("""
### Bootstrap intervals

First seed, best checkpoint: 95 % percentile intervals from resampling test trajectories (the axis and
the probes stay fixed).
"""),
    code('''
ci = tables.results_table({m: results[m][seeds[0]]["best"]["test"] for m in method_list}, with_ci=True)
tables.write_table(ci, "03_pharl_vs_motion_ci", caption="Test metrics with trajectory-bootstrap 95% intervals (seed 0, best checkpoint).")
display(Markdown(tables.render_markdown(ci)))'''),
    md("""
## Category means along the severity axis

The axis runs from the train-split Supported centroid to the Head centroid (Eq. 8). The paper's claim is
an ordering Head ≻ Trunk ≻ Supported of the test-split class means.
"""),
    code('''
means = {m: results[m][seeds[0]]["best"]["test"]["category_means"] for m in method_list}
plots.plot_category_means(means, name="03_category_means")
for m, cm in means.items():
    mu = [cm.get(c, {}).get("mean", float("nan")) for c in CLASS_NAMES]
    print(f"{m:10s} " + "  ".join(f"{c} {v:+.3f}" for c, v in zip(CLASS_NAMES, mu))
          + f"   Head > Trunk > Supported: {mu[2] > mu[1] > mu[0]}")'''),
]

NOTEBOOKS["01_datasets"] = [
    md("""
# 01 · Datasets: the benchmark, its splits and its ground truth

The paper aggregates Le2i, URFD, CAUCAFall and GMDCSA-24 into one benchmark (its Table 1, §4.1). They
cannot be shipped, so the default benchmark is **SimFall**: falls and daily activities simulated with
MuJoCo on a procedural humanoid and rendered in four domains that mirror the real datasets' capture
conditions. Unlike the real datasets, SimFall knows which body parts struck the ground and how hard,
so later notebooks can measure how faithful the physics labels are. Real datasets join when their
roots are given (`PHARL_DATA_<NAME>`, `datasets=...`).
"""),
    params(),
    code(SETUP + """
import json
import numpy as np
from pharl_lib.data.simfall import stats
from pharl_lib.data.simfall.generate import simfall_root
from pharl_lib.data.video import sample_frames
from pharl_lib.evaluation import plots, tables

index = pipeline.benchmark(cfg, progress=False)
video_path = pipeline.video_path_fn(cfg)"""),
    md("""
## Table 1: trajectories per dataset

The paper's format (Total / Fall / No-fall). SimFall rows are its four domains; in the `paper` profile
their counts equal Table 1's (CAUCAFall 100, GMDCSA-24 160, Le2i 190, URFD 100).
"""),
    code("""
t1 = stats.table1_by_domain(index)
tables.write_table(t1, "01_table1", best={}, caption="Dataset information (trajectories).", digits=0)
t1"""),
    md("""
## Splits

Trajectory-level splits in the paper's 438/56/56 proportions, stratified on fall / no-fall and on
head contact, subjects kept apart. Windows are fixed-length and overlapping, on each video's own clock.
"""),
    code("""
win = pipeline.windows(cfg, index)
pd.concat({"trajectories": index.groupby("split").size(), "windows": win.groupby("split").size()},
          axis=1).reindex(["train", "val", "test"])"""),
]

NOTEBOOKS["01_datasets"] += [
    md("""
## SimFall: frames and ground-truth contacts

One fall per domain: frames across the trajectory above its ground-truth contact intervals per body
group, as recorded by the humanoid's contact sensors, with the ground-truth window labels beneath
(`gt_union`: Supported / Trunk / Head). The shaded span is the fall interval.
"""),
    code("""
sim = index[index.dataset == "simfall"]
gt = pipeline.gt_labels(cfg, index, win) if len(sim) else None
gtwin = win.join(gt) if gt is not None else None
outcomes = stats.trajectory_outcomes(index, simfall_root(cfg) / "contacts") if len(sim) else None
for dom, rows in (sim.assign(domain=[json.loads(m)["domain"] for m in sim.meta]).groupby("domain") if len(sim) else []):
    o = outcomes.set_index("traj_id").loc[rows.traj_id]
    pick = o[o.fall].sort_values("outcome", key=lambda c: c.map({"Head": 0, "Trunk": 1, "Supported": 2})).index[0]
    row = rows.set_index("traj_id").loc[pick]
    frames, times = sample_frames(video_path(rows[rows.traj_id == pick].iloc[0]), k=6)
    recs = pipeline.paths.read_json(simfall_root(cfg) / "contacts" / f"{pick}.json")["records"]
    fi = (row.fall_start / row.fps, row.fall_end / row.fps) if pd.notna(row.fall_start) else None
    m = json.loads(row.meta)
    plots.plot_trajectory(frames, times, recs, gtwin[gtwin.traj_id == pick], label_col="gt_union",
                          duration_s=row.n_frames / row.fps, fall_interval=fi, name=f"01_simfall_{dom}",
                          title=f"{dom}-like · {m['initiation']} {m['direction']} · response {m['response']} · {o.loc[pick, 'outcome']}")"""),
    md("""
## Ground-truth outcomes over the falls

Which body parts strike and how hard comes from the simulation. Real falls in long-term care strike
the head in roughly 10-40 % of cases, with head and pelvis impact speeds of about 1-5 m/s
(`docs/physics.md`); the tables below are what this benchmark's physics produced.
"""),
    code("""
if outcomes is not None:
    display(stats.outcome_summary(outcomes))
    display(stats.speed_quantiles(outcomes).round(2))"""),
    code("""
if outcomes is not None:
    with plots.paper_style():
        fig, ax = plots.plt.subplots(figsize=(4.2, 2.0))
        falls = outcomes[outcomes.fall]
        ax.hist([falls.head_speed.dropna(), falls.pelvis_speed.dropna()], bins=np.linspace(0, 7, 15),
                label=["head", "pelvis"], color=[plots.GROUP_COLORS["head"], plots.GROUP_COLORS["trunk"]])
        ax.axvspan(1, 5, color="0.9", zorder=0)
        ax.set_xlabel("impact (approach) speed at contact onset, m/s"); ax.set_ylabel("falls"); ax.legend()
    plots.save_figure(fig, "01_impact_speeds")"""),
    md("""
## Daily activities: controlled ground contacts

Lying down or sitting on the floor are the kinematic twins of falls: the trunk touches the ground, but
slowly. Their ground-truth trunk contacts, against the falls':
"""),
    code("""
if outcomes is not None:
    display(outcomes.groupby(["kind", "activity"])[["trunk_speed", "trunk_impact_impulse", "head_speed"]]
            .median().round(2).rename(columns=lambda c: "median " + c))"""),
    md("""
## Same scenario, different protective response

Two simulations of one scenario that differ only in the protective response. The outcome is measured,
not scripted, so the response can change which body parts strike.
"""),
    code("""
from pharl_lib.data.simfall.pairs import response_pair

pair = response_pair(cfg, domain="urfd", seed=cfg.simfall.seed) if len(sim) else None
if pair is None:
    print("no pair with different outcomes found in this profile's search budget")
else:
    sc = pair["scenario"]
    with plots.paper_style():
        fig, axes = plots.plt.subplots(2, 2, figsize=(7.0, 3.6), gridspec_kw={"height_ratios": [1.1, 1]})
    for col, (resp, out, fr, recs) in enumerate(zip(pair["responses"], pair["outcomes"], pair["frames"], pair["contacts"])):
        k = np.linspace(0, len(fr) - 1, 4).astype(int)
        plots.plot_frame_strip(fr[k], k / pair["fps"], ax=axes[0, col], title=f"response: {resp} → {out}")
        plots.plot_contact_timeline(recs, duration_s=len(fr) / pair["fps"], ax=axes[1, col])
    fig.suptitle(f"{sc['initiation']} {sc['direction']} fall, stature {sc['stature']:.2f} m, mass {sc['mass']:.0f} kg", fontsize=8)
    fig.tight_layout(); plots.save_figure(fig, "01_response_pair")"""),
    md("""
## Ground-truth window class balance

Windows labelled from the ground-truth contacts in the `union` mode (in-window contacts plus what
happens within the continuation horizon after the window). The paper reports a train split of about
56 % Supported, 34 % Trunk and 10 % Head windows.
"""),
    code("""
if gtwin is not None:
    bal = (pd.crosstab(gtwin.split, gtwin.gt_union.map(dict(enumerate(stats.CLASS_NAMES))), normalize="index") * 100)
    bal = bal.reindex(index=["train", "val", "test"], columns=list(stats.CLASS_NAMES), fill_value=0).round(1)
    bal.loc["paper (train)"] = [56.0, 34.0, 10.0]
    display(bal)"""),
    md("""
## Real datasets

A few frames of each real dataset given (none in the default run).
"""),
    code("""
for ds in [d for d in cfg.data.datasets if d != "simfall"]:
    rows = index[index.dataset == ds]
    for _, row in rows.groupby("fall").head(1).iterrows():
        frames, times = sample_frames(video_path(row), k=5)
        plots.plot_frame_strip(frames, times, title=f"{ds} · {row.traj_id} · {'fall' if row.fall else 'no fall'}")"""),
]


def build(names: list[str]) -> None:
    for name, cells in NOTEBOOKS.items():
        if names and name[:2] not in names and name not in names:
            continue
        nb = nbformat.v4.new_notebook()
        nb.cells = cells
        nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
        nb.metadata["language_info"] = {"name": "python"}
        nbformat.write(nb, NB_DIR / f"{name}.ipynb")
        print(f"wrote notebooks/{name}.ipynb")


if __name__ == "__main__":
    build(sys.argv[1:])
