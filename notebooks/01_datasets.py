# ---
# jupyter:
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 01 · Datasets: the benchmark, its splits and its ground truth
#
# The paper aggregates Le2i, URFD, CAUCAFall and GMDCSA-24 into one benchmark (its Table 1, §4.1). They
# cannot be shipped, so the default benchmark is **SimFall**: falls and daily activities simulated with
# MuJoCo on a procedural humanoid and rendered in four domains that mirror the real datasets' capture
# conditions. Unlike the real datasets, SimFall knows which body parts struck the ground and how hard,
# so later notebooks can measure how faithful the physics labels are. Real datasets join when their
# roots are given (`PHARL_DATA_<NAME>`, `datasets=...`).

# %% tags=["parameters"]
profile = "cpu"          # smoke | cpu | paper (PHARL_PROFILE overrides)
datasets = "simfall"     # comma-separated: simfall,le2i,urfd,caucafall,gmdcsa24

# %%
import pandas as pd
from IPython.display import Markdown, display

from pharl_lib import load_config, paths, pipeline
from pharl_lib.provenance import run_note

cfg = load_config(profile, {"data": {"datasets": [d for d in datasets.split(",") if d]}})
run_note(cfg);
import json
import numpy as np
from pharl_lib.simfall import stats
from pharl_lib.simfall.generate import simfall_root
from pharl_lib.video import sample_frames
from pharl_lib.evaluation import plots, tables
from pharl_lib.outcomes import CLASS_NAMES, HIERARCHY

index = pipeline.benchmark(cfg, progress=False)
video_path = pipeline.video_path_fn(cfg)

# %% [markdown]
# ## Table 1: trajectories per dataset
#
# The paper's format (Total / Fall / No-fall). SimFall rows are its four domains; in the `paper` profile
# their counts equal Table 1's (CAUCAFall 100, GMDCSA-24 160, Le2i 190, URFD 100).

# %%
t1 = stats.table1_by_domain(index)
tables.write_table(t1, "01_table1", best={}, caption="Dataset information (trajectories).", digits=0)
t1

# %% [markdown]
# ## Splits
#
# Trajectory-level splits in the paper's 438/56/56 proportions, stratified on fall / no-fall and on
# head contact, subjects kept apart. Windows are fixed-length and overlapping, on each video's own clock.

# %%
win = pipeline.windows(cfg, index)
pd.concat({"trajectories": index.groupby("split").size(), "windows": win.groupby("split").size()},
          axis=1).reindex(["train", "val", "test"])

# %% [markdown]
# ## SimFall: frames and ground-truth contacts
#
# One fall per domain: frames across the trajectory above its ground-truth contact intervals per body
# group, as recorded by the humanoid's contact sensors, with the ground-truth window labels beneath
# (`gt_union`: Supported / Trunk / Head). The shaded span is the fall interval.

# %%
sim = index[index.dataset == "simfall"]
gt = pipeline.gt_labels(cfg, index, win) if len(sim) else None
gtwin = win.join(gt) if gt is not None else None
outcomes = stats.trajectory_outcomes(index, simfall_root(cfg) / "contacts") if len(sim) else None
for dom, rows in (sim.assign(domain=[json.loads(m)["domain"] for m in sim.meta]).groupby("domain") if len(sim) else []):
    o = outcomes.set_index("traj_id").loc[rows.traj_id]
    pick = o[o.fall].sort_values("outcome", key=lambda c: c.map({CLASS_NAMES[k]: i for i, k in enumerate(HIERARCHY)})).index[0]
    row = rows.set_index("traj_id").loc[pick]
    frames, times = sample_frames(video_path(rows[rows.traj_id == pick].iloc[0]), k=6)
    recs = paths.read_json(simfall_root(cfg) / "contacts" / f"{pick}.json")["records"]
    fi = (row.fall_start / row.fps, row.fall_end / row.fps) if pd.notna(row.fall_start) else None
    m = json.loads(row.meta)
    plots.show(plots.plot_trajectory(
        frames, times, recs, gtwin[gtwin.traj_id == pick], label_col="gt_union", duration_s=row.n_frames / row.fps,
        fall_interval=fi, name=f"01_simfall_{dom}",
        title=f"{dom}-like · {m['initiation']} {m['direction']} · response {m['response']} · {o.loc[pick, 'outcome']}"))

# %% [markdown]
# ## Ground-truth outcomes over the falls
#
# Which body parts strike and how hard comes from the simulation. Real falls in long-term care strike
# the head in roughly 10-40 % of cases, with head and pelvis impact speeds of about 1-5 m/s
# (`docs/physics.md`); the tables below are what this benchmark's physics produced.

# %%
if outcomes is not None:
    display(stats.outcome_summary(outcomes))
    display(stats.speed_quantiles(outcomes).round(2))

# %%
if outcomes is not None:
    with plots.paper_style():
        fig, ax = plots.plt.subplots(figsize=(4.2, 2.0))
        falls = outcomes[outcomes.fall]
        ax.hist([falls.head_speed.dropna(), falls.pelvis_speed.dropna()], bins=np.linspace(0, 7, 15),
                label=["head", "pelvis"], color=[plots.GROUP_COLORS["head"], plots.GROUP_COLORS["trunk"]])
        ax.axvspan(1, 5, color="0.9", zorder=0)
        ax.set_xlabel("impact (approach) speed at contact onset, m/s"); ax.set_ylabel("falls"); ax.legend()
    plots.save_figure(fig, "01_impact_speeds"); plots.show(fig)

# %% [markdown]
# ## Daily activities: controlled ground contacts
#
# Lying down or sitting on the floor are the kinematic twins of falls: the trunk touches the ground, but
# slowly. Their ground-truth trunk contacts, against the falls':

# %%
if outcomes is not None:
    display(outcomes.groupby(["kind", "activity"])[["trunk_speed", "trunk_impact_impulse", "head_speed"]]
            .median().round(2).rename(columns=lambda c: "median " + c))

# %% [markdown]
# ## Same scenario, different protective response
#
# Two simulations of one scenario that differ only in the protective response. The outcome is measured,
# not scripted, so the response can change which body parts strike.

# %%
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
    fig.tight_layout(); plots.save_figure(fig, "01_response_pair"); plots.show(fig)

# %% [markdown]
# ## Ground-truth window class balance
#
# Windows labelled from the ground-truth contacts in the `union` mode (in-window contacts plus what
# happens within the continuation horizon after the window). The paper reports a train split of about
# 56 % Supported, 34 % Trunk and 10 % Head windows.

# %%
if gtwin is not None:
    bal = (pd.crosstab(gtwin.split, gtwin.gt_union.map(dict(enumerate(CLASS_NAMES))), normalize="index") * 100)
    bal = bal.reindex(index=["train", "val", "test"], columns=list(CLASS_NAMES), fill_value=0).round(1)
    bal.loc["paper (train)"] = [56.0, 34.0, 10.0]
    display(bal)

# %% [markdown]
# ## Real datasets
#
# A few frames of each real dataset given (none in the default run).

# %%
for ds in [d for d in cfg.data.datasets if d != "simfall"]:
    rows = index[index.dataset == ds]
    for _, row in rows.groupby("fall").head(1).iterrows():
        frames, times = sample_frames(video_path(row), k=5)
        plots.show(plots.plot_frame_strip(frames, times, title=f"{ds} · {row.traj_id} · {'fall' if row.fall else 'no fall'}"))

# %% [markdown]
# ## Checks
#
# The notebook fails here if a table came out empty or with missing values.

# %%
assert len(t1) > 0 and t1.select_dtypes("number").notna().all().all()
assert set(win.split) <= {"train", "val", "test"} and len(win) > 0
if gtwin is not None:
    assert list(bal.index[:3]) == ["train", "val", "test"] and np.isfinite(bal.to_numpy()).all()
