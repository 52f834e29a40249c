"""Training curves: loss terms and validation loss per epoch from a trainer's JSONL log."""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Iterable, Mapping, Sequence

import numpy as np

from .style import finish, paper_style, plt

# ------------------------------------------------------------------------------------------ training

_NOT_LOSS = {"epoch", "step", "iter", "lr", "time", "time_s", "seconds", "seed", "lambda_phys", "bank_fill",
             "windows_per_s"}
CHANCE = "_chance"   # ``<term>_chance``: the term's chance value (the trainer's physics_chance), a reference line


def read_jsonl(path) -> list:
    """Records of a JSONL file (blank lines skipped); a malformed line raises naming the file and line."""
    out = []
    p = Path(path)
    for n, line in enumerate(p.read_text().splitlines(), 1):
        if not line.strip():
            continue
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError as e:
            raise ValueError(f"{p.name}:{n}: not a JSON line ({e.msg})") from None
    return out


def _is_num(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and v is not None


def loss_keys(records: Sequence[Mapping]) -> list:
    """Loss keys of a training log in first-seen order: ``loss``/``val_loss``, every key containing
    ``loss``, and every loss term ``k`` that also has a validation twin ``val_k`` (the trainer's
    ``motion``/``physics``/``var`` with ``val_motion``/...)."""
    seen = []
    for r in records:
        for k, v in r.items():
            if _is_num(v) and k not in seen:
                seen.append(k)
    keys = []
    for k in seen:
        if k in _NOT_LOSS or k.endswith(CHANCE):
            continue
        if "loss" in k.lower() or f"val_{k}" in seen or (k.startswith("val_") and k[4:] in keys):
            keys.append(k)
    return keys


def plot_loss_curves(log, keys: Iterable[str] | None = None, x: str = "epoch", axes=None,
                     name: str | None = None, title: str | None = None):
    """Training loss and its terms (left) and validation loss and terms (right) per epoch, from a JSONL
    training log (``pharl_lib.learning.train``'s ``log.jsonl``).

    ``log`` is a path or a list of records. Event lines (``{"event": ...}``) and records without ``x`` are
    skipped; several records per ``x`` are averaged. Keys: ``keys``, or :func:`loss_keys`; ``val*`` keys go
    to the right panel. Missing values are gaps. A key ``k`` whose chance value ``k_chance`` is logged
    (``physics_chance`` / ``val_physics_chance``: ``learning.objectives.physics_chance``) gets it as a
    dashed line in its colour, labelled ``k at chance``; a log without it plots as before.
    """
    recs = read_jsonl(log) if isinstance(log, (str, Path)) else list(log)
    recs = [r for r in recs if isinstance(r, Mapping) and x in r and "event" not in r]
    keys = loss_keys(recs) if keys is None else list(keys)
    val_keys = [k for k in keys if k.lower().startswith("val")]
    train_keys = [k for k in keys if k not in val_keys]
    xs = sorted({r[x] for r in recs})

    def series(k):
        out = []
        for xv in xs:
            vals = [float(r[k]) for r in recs if r[x] == xv and _is_num(r.get(k)) and math.isfinite(float(r[k]))]
            out.append(np.mean(vals) if vals else np.nan)
        return np.asarray(out)

    if axes is None:
        with paper_style():
            fig, axes = plt.subplots(1, 2, figsize=(6.2, 2.2))
    fig = axes[0].figure
    logged = {k for r in recs for k in r}

    def draw(ax, k, main):
        (line,) = ax.plot(xs, series(k), marker="o", markersize=2.5, label=k, linewidth=1.6 if k == main else 1.0)
        if k + CHANCE in logged:
            ax.plot(xs, series(k + CHANCE), linestyle="--", linewidth=0.9, color=line.get_color(),
                    label=f"{k} at chance")

    with paper_style():
        for k in train_keys:
            draw(axes[0], k, "loss")
        for k in val_keys:
            draw(axes[1], k, "val_loss")
        axes[0].set_title("training loss terms")
        axes[1].set_title("validation loss")
        for a in axes:
            a.set_xlabel(x)
            a.set_ylabel("loss")
            if a.get_legend_handles_labels()[0]:
                a.legend()
        if title:
            fig.suptitle(title)
    return finish(fig, name)
