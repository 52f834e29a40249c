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
### Generalisation or memorisation?

A trajectory-contrastive encoder can satisfy its loss by recognising each trajectory (room, camera,
actor) rather than the body's motion. Two diagnostics: the share of windows whose nearest neighbour in
the embedding comes from their own trajectory, and the probes' AUC on the train split they were fitted
on against the test split.
"""),
    code('''
diag = pd.DataFrame([{
    "method": m, "seed": s,
    "same-trajectory nearest neighbour": r["best"]["same_trajectory_nn"],
    "contact AUC train": r["best"]["train"]["metrics"]["contact_auc"],
    "contact AUC test": r["best"]["test"]["metrics"]["contact_auc"],
    "fall AUC train": r["best"]["train"]["metrics"]["fall_auc"],
    "fall AUC test": r["best"]["test"]["metrics"]["fall_auc"],
    "Spearman train": r["best"]["train"]["metrics"]["spearman_rho"],
    "Spearman test": r["best"]["test"]["metrics"]["spearman_rho"]} for m, rs in results.items() for s, r in rs.items()])
tables.write_table(diag.groupby("method", sort=False).mean(numeric_only=True).drop(columns="seed").reset_index(),
                   "03_memorisation", best={}, caption="Memorisation diagnostics (best checkpoint, mean over seeds).")
diag.groupby("method", sort=False).mean(numeric_only=True).drop(columns="seed").round(3)'''),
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
from pharl_lib.simfall import stats
from pharl_lib.simfall.generate import simfall_root
from pharl_lib.video import sample_frames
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
from pharl_lib.simfall.pairs import response_pair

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

NOTEBOOKS["02_simulation_labels"] = [
    md("""
# 02 · Physics labels: motion, retargeting, simulation, contacts and window labels

PHARL's weak supervision (paper §3.4) turns estimated 3D motion into window labels (Supported / Trunk /
Head): the motion is retargeted onto a MuJoCo humanoid, simulated (a tracking run over the whole
trajectory and a short continuation from every window boundary), and the resulting contact impulses
become labels by temporal alignment, boundary completion and reliability filtering, with the hierarchy
Head ≻ Trunk ≻ Supported. On SimFall the labeller sees only noisy joints (an estimator-noise model), never
the true motion; the generator's own contacts are the ground truth, so this notebook can measure what
the paper could not: how right the labels are.
"""),
    params('n_subset = 24           # trajectories re-labelled for the noise and sensitivity sweeps'),
    code(SETUP + """
import json
import numpy as np
from pharl_lib.simfall.generate import simfall_root
from pharl_lib.video import sample_frames
from pharl_lib.evaluation import plots, tables
from pharl_lib.motion import load_motion, mpjpe
from pharl_lib.physics import fidelity, labels as L
from pharl_lib.physics.retarget import retarget
from pharl_lib.physics.view import render_retargeted
from pharl_lib.seeding import rng

NAMES = {0: "Supported", 1: "Trunk", 2: "Head"}
index = pipeline.benchmark(cfg, progress=False)
lab = pipeline.labels(cfg, index, progress=False)
cdir = pipeline.contacts_dir(cfg, index)
sim = index[index.dataset == "simfall"]
domain = {r.traj_id: json.loads(r.meta).get("domain", r.dataset) if r.dataset == "simfall" else r.dataset
          for r in index.itertuples()}
lab["domain"] = lab.traj_id.map(domain)"""),
    md("""
## One trajectory, end to end

A test-split fall: video frames; the humanoid retargeted to the *noisy* joints, rendered from the video's
own camera (the labeller's world is the floor only); the contacts of the labeller's simulation
(continuation contacts hatched) with its `union` window labels; and the generator's ground truth.
"""),
    code("""
falls = lab[(lab.split == "test") & lab.fall & lab.traj_id.isin(sim.traj_id)]
pick = falls.sort_values("gt_union", ascending=False).traj_id.iloc[0] if len(falls) else lab.traj_id.iloc[0]
row = index.set_index("traj_id").loc[pick]
mot = load_motion(pipeline.motion_dir(cfg, index) / f"{pick}.npz")
gt_joints = np.load(simfall_root(cfg) / "joints" / f"{pick}.npz")["joints"]
rt = retarget(mot.joints, mot.conf, mot.fps, name=pick)
print(f"{pick}: estimator noise MPJPE {100 * mpjpe(mot.joints, gt_joints):.1f} cm, "
      f"IK fit error to the noisy joints {100 * rt.mean_error:.1f} cm, stature estimate {rt.stature:.2f} m")
video, times = sample_frames(pipeline.video_path_fn(cfg)(index[index.traj_id == pick].iloc[0]), k=6)
hum = render_retargeted(rt, json.loads(row.meta)["camera"], int(row.width), int(row.height))
hum = hum[np.clip(np.round(times * mot.fps).astype(int), 0, len(hum) - 1)]
pred = pipeline.paths.read_json(cdir / f"{pick}.json")["records"]
truth = pipeline.paths.read_json(simfall_root(cfg) / "contacts" / f"{pick}.json")["records"]
w = lab[lab.traj_id == pick]
dur = row.n_frames / row.fps
with plots.paper_style():
    fig, ax = plots.plt.subplots(4, 1, figsize=(7.0, 6.4), gridspec_kw={"height_ratios": [1, 1, 1.1, 1.1]})
plots.plot_frame_strip(video, times, ax=ax[0], title="video")
plots.plot_frame_strip(hum, times, ax=ax[1], title="retargeted humanoid, same camera")
plots.plot_contact_timeline(pred, w, label_col="union", duration_s=dur, ax=ax[2], title="labeller: simulated contacts, union labels")
plots.plot_contact_timeline(truth, w, label_col="gt_union", duration_s=dur, ax=ax[3], title="ground truth")
fig.tight_layout(); plots.save_figure(fig, "02_end_to_end");"""),
    md("""
## Label distribution per split

Pipeline labels (mode `union`, the paper's 0.0 N·s threshold) against the paper's train split of about
56 % Supported, 34 % Trunk and 10 % Head.
"""),
    code("""
dist = (pd.crosstab(lab.split, lab.union.map(NAMES), normalize="index") * 100).round(1)
dist = dist.reindex(index=["train", "val", "test"], columns=list(NAMES.values()), fill_value=0)
dist.loc["paper (train)"] = [56.0, 34.0, 10.0]
dist"""),
    md("""
## Label fidelity

Pipeline labels against ground-truth labels, per label mode (the paper's ablation arms: `window` =
Continuation ×, `continuation` = Window ×, `trajectory` = Denoising ×). Accuracy, macro-F1 and Cohen's κ
over SimFall windows, then per domain for `union`.
"""),
    code("""
simlab = lab[lab.traj_id.isin(sim.traj_id)]
fid = fidelity.fidelity_table(simlab)
fid_dom = fidelity.fidelity_table(simlab, modes=["union"], by="domain")
tables.write_table(fid[["mode", "n", "accuracy", "macro_f1", "kappa"]], "02_label_fidelity",
                   caption="Label fidelity: pipeline vs ground-truth window labels (SimFall, threshold 0 N s).")
display(fid[["mode", "n", "accuracy", "macro_f1", "kappa"]].round(3))
display(fid_dom[["group", "n", "accuracy", "macro_f1", "kappa"]].round(3))"""),
    code("""
cm = fid[fid["mode"] == "union"][[f"cm_{t}{p}" for t in range(3) for p in range(3)]].to_numpy().reshape(3, 3)
plots.plot_confusion(cm, name="02_confusion_union", title="union labels vs ground truth");"""),
    md("""
### The paper's threshold and a calibrated one

The paper keeps any positive impulse (0.0 N·s). A threshold calibrated on the train split's ground truth
(per group, on the impulse measure that agrees best) is scored on the validation and test windows.
"""),
    code("""
contacts_by_traj = pipeline.read_contacts(cdir, simlab.traj_id.unique())
cal = L.calibrate_threshold(simlab, contacts_by_traj, "gt_union", mode="union", split="train")
relab = L.window_labels(simlab.drop(columns=list(L.MODES) + ["label_flag"]), contacts_by_traj,
                        threshold=cal["threshold"], impulse_key=cal["impulse_key"])
held = simlab.split.isin(["val", "test"])
both = pd.DataFrame([
    {"threshold": "paper: 0.0 N·s on impulse", **fidelity.agreement(simlab.gt_union[held], simlab.union[held])},
    {"threshold": "calibrated: " + (", ".join(f"{g} {v:.1f}" for g, v in cal["threshold"].items())
                                    if isinstance(cal["threshold"], dict) else f"{cal['threshold']:.1f}")
                  + f" N·s on {cal['impulse_key']}",
     **fidelity.agreement(simlab.gt_union[held], relab.union[held])}]).drop(columns="confusion")
both.round(3)"""),
    md("""
## Fidelity against the estimator-noise level

A subset of trajectories re-labelled from ground-truth joints passed through the noise model at several
levels (1.0 is the default, about a monocular world-grounded estimator).
"""),
    code("""
ids = sorted(sim.traj_id)
n = min(n_subset, 6) if cfg.profile == "smoke" else n_subset   # smoke: a quick look only
sub_ids = list(rng(cfg.physics.seed, "subset").choice(ids, size=min(n, len(ids)), replace=False))
gt_sub = pipeline.simfall_ground_truth(cfg, index, sub_ids)
wsub = lab[lab.traj_id.isin(sub_ids)]
noise = fidelity.noise_sweep(gt_sub, wsub, cfg, levels=(0.0, 0.5, 1.0, 2.0))
with plots.paper_style():
    fig, ax = plots.plt.subplots(figsize=(3.4, 2.2))
    for m, g in noise[noise.group == "all"].groupby("mode"):
        ax.plot(g.noise_level, g.macro_f1, marker="o", label=m)
    ax.set_xlabel("estimator-noise level (1 = default)"); ax.set_ylabel("macro-F1 vs ground truth"); ax.legend()
plots.save_figure(fig, "02_fidelity_vs_noise")
noise[noise.group == "all"].pivot(index="noise_level", columns="mode", values="macro_f1").round(3)"""),
    md("""
## Sensitivity analysis

The paper's stated future work: one labeller setting changed at a time on the same subset, at the
default noise level. Boundary velocity compares the paper's zero-velocity continuation with
finite-differenced reference velocities.
"""),
    code("""
grid = {"friction": [0.5, 1.0, 1.5], "solref_timeconst": [0.01, 0.02, 0.04],
        "impulse_threshold": [0.0, 5.0, 20.0, 60.0], "horizon_s": [0.25, 0.5, 1.0],
        "boundary_velocity": ["zero", "finite-difference"]}
sens = pd.concat([fidelity.sensitivity(gt_sub, wsub, cfg, p, v, modes=["union"]) for p, v in grid.items()])
sens = sens[sens.group == "all"]
with plots.paper_style():
    fig, axes = plots.plt.subplots(1, len(grid), figsize=(9.0, 2.0), sharey=True)
    for ax, (p, g) in zip(axes, sens.groupby("parameter", sort=False)):
        ax.plot([str(v) for v in g.value], g.macro_f1, marker="o", color="k")
        ax.set_title(p); ax.tick_params(axis="x", rotation=30)
    axes[0].set_ylabel("union macro-F1")
fig.tight_layout(); plots.save_figure(fig, "02_sensitivity")
sens[["parameter", "value", "n", "accuracy", "macro_f1", "kappa"]].round(3)"""),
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
