"""Table 2's two schedules: the shared one, and each method at its best.

- **shared**: the profile's own ``train`` settings for every method (lr 1e-3, cosine, 2 epochs in `cpu`):
  the paper's protocol, one schedule for all.
- **at its best**: each method at its chosen cell of the tuning grid (``python -m pharl_lib.studies.tuning``
  on the selection world; ``figures/04_tuning_chosen.csv``, which names the profile it was chosen for).
  A chosen cell is a few ``train`` overrides (lr, epochs and, for Barlow Twins, its D, B or lambda).

:func:`chosen_overrides` reads the table, :func:`at_best` applies a method's cell to a config, and
:func:`variant_sets` turns a cell into the ``--set`` items the freeze file declares it with
(``python -m pharl_lib freeze --at-best``), so the report world may score it.
"""
from __future__ import annotations

import json
from pathlib import Path

import pandas as pd

from .. import paths
from ..config import Config, with_overrides

CHOSEN_TABLE = "04_tuning_chosen.csv"
CHOSEN_COLUMNS = ["method", "variant", "lr", "epochs", "seeds", "status", "rho", "rho_std", "rho_gt",
                  "rho_gt_std", "profile", "overrides"]


def chosen_path() -> Path:
    """The tuning study's chosen-cell table: under ``PHARL_FIGURES`` when that folder holds one (the study was
    run there), else the repository's ``figures/`` (a notebook re-run into a scratch folder, as
    ``make identical`` does, still reads the committed cells)."""
    here = paths.figures_dir() / CHOSEN_TABLE
    return here if here.exists() else paths.REPO / "figures" / CHOSEN_TABLE


def chosen_overrides(table: pd.DataFrame | str | Path | None = None, profile: str | None = None) -> dict[str, dict]:
    """``{method: overrides}``: each method's chosen cell (``figures/04_tuning_chosen.csv``, or the table or
    file given) as overrides of the profile, e.g. ``{"train": {"lr": 0.001, "epochs": 6}}``. ``profile``:
    only cells chosen for that profile (a cell chosen on `cpu` says nothing about `smoke`). Methods without a
    chosen cell are left out. A missing or malformed file raises ``ValueError`` naming it."""
    where = "table"
    if not isinstance(table, pd.DataFrame):
        path = Path(table) if table is not None else chosen_path()
        where = paths.relpath(path) if path.resolve().is_relative_to(paths.REPO) else str(path)
        if not path.exists():
            raise ValueError(f"{where}: no chosen-cell table; run `python -m pharl_lib.studies.tuning` first")
        table = pd.read_csv(path, keep_default_na=False)
    missing = [c for c in ("method", "status", "profile", "overrides") if c not in table.columns]
    if missing:
        raise ValueError(f"{where}: not a chosen-cell table, no column {missing} (expected {CHOSEN_COLUMNS})")
    out = {}
    for i, r in table[table.status == "chosen"].iterrows():
        if profile is not None and str(r["profile"]) != profile:
            continue
        try:
            ov = json.loads(r["overrides"])
        except (TypeError, json.JSONDecodeError) as err:
            raise ValueError(f"{where}: row {i + 2} ({r['method']}): overrides are not JSON: {err}") from None
        if not isinstance(ov, dict) or set(ov) - {"train"}:
            raise ValueError(f"{where}: row {i + 2} ({r['method']}): a cell overrides train settings only, got {ov}")
        out[str(r["method"])] = ov
    return out


def at_best(cfg: Config, method: str, chosen: dict[str, dict]) -> Config:
    """``cfg`` with ``method``'s chosen cell applied (validated); ``cfg`` itself when it has none."""
    return with_overrides(cfg, chosen[method]) if method in chosen else cfg


SCHEDULES = ("shared", "best")


def schedule_config(cfg: Config, method: str, schedule: str, chosen: dict[str, dict] | None = None) -> Config | None:
    """The config ``method`` trains under in ``schedule``: ``cfg`` for ``shared``; for ``best`` its chosen
    cell (``chosen``, default :func:`chosen_overrides` for ``cfg``'s profile), or ``None`` when it has none
    or when the cell is the shared schedule itself (then the shared run is that run)."""
    if schedule not in SCHEDULES:
        raise ValueError(f"unknown schedule {schedule!r}: expected one of {SCHEDULES}")
    if schedule == "shared":
        return cfg
    chosen = chosen_overrides(profile=cfg.profile) if chosen is None else chosen
    best = at_best(cfg, method, chosen)
    return best if best.section_hash("train") != cfg.section_hash("train") else None


def variant_sets(overrides: dict) -> list[str]:
    """A cell's overrides as ``--set`` items, e.g. ``["train.epochs=6", "train.lr=0.0001"]`` (sorted)."""
    def items(d: dict, prefix: str):
        for k, v in sorted(d.items()):
            if isinstance(v, dict):
                yield from items(v, f"{prefix}{k}.")
            else:
                yield f"{prefix}{k}={json.dumps(v) if isinstance(v, str) else repr(v)}"
    return list(items(overrides, ""))
