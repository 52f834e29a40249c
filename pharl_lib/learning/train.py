"""Paper §3.5 / §4.4 trainer: one (method, seed) run on the windows' memory-mapped clips.

``train_run(cfg, clips, windows, method, seed, run_dir)`` trains a :class:`PHARLEncoder` with AdamW at
``cfg.train.lr`` for ``cfg.train.epochs`` epochs and writes into ``run_dir``:

- ``run.json``: config hash, method, seed, full config, argv (written once; a later call whose config
  hash differs raises :class:`RunDirMismatch` instead of resuming);
- ``log.jsonl``: a ``start``/``resume`` line, then one line per epoch (each loss term, validation loss
  and terms, lr, lambda_phys, skipped anchors, time, windows/s, and the collapse monitor ``z_std`` /
  ``val_z_std``: mean per-dimension std of the normalised embedding, ``monitor.py``);
- ``checkpoint.pt`` (every epoch: model, optimizer, bank, torch RNG state, counters, history), so a
  killed run resumes at the last finished epoch and continues identically (all randomness is derived
  per epoch from ``(seed, epoch)``);
- ``best.pt`` (minimum validation loss) and ``final.pt``: ``{"model": state_dict, ...}`` plain data,
  loadable with ``torch.load(..., weights_only=True)``; ``result.json`` (with ``collapse``: the
  monitor at the selected and final epochs beside the healthy 1/sqrt(D)).

Validation (split ``val``) runs every epoch in eval mode, with the bank frozen (read, never written),
a fixed sampler order and fixed augmentation generator, and the full ``lambda_phys`` (not the warm-up
value), so validation losses of different epochs are comparable for checkpoint selection.

Methods are :class:`MethodSpec` entries of :data:`METHODS`; :func:`register_method` adds one (a
baseline with its own loss passes ``objective`` and, if it trains extra modules, ``build_extra``):

- ``pharl``: L_motion with the Eq. (4) mask + lambda_phys L_physics (exact class, Eq. 6-7) +
  lambda_var L_var (VICReg hinge on the pre-normalisation projections); stratified sampler.
- ``pharl-binary``: the same with Head and Trunk grouped as one class in L_physics.
- ``pharl-window`` / ``pharl-continuation`` / ``pharl-trajectory``: full PHARL trained on one label mode
  (window-only, continuation-only, trajectory-level "no denoising"): the paper's Table 3 ablations.
- ``vanilla``: L_motion alone (Eq. 1: no mask), no physics, no L_var; plain sampler.
- the other §4.3 baselines (``hnm``, ``bt``, ``simsiam``, ``cd``, ``mgc``, ``vanilla-out``) are
  registered by ``learning/baselines`` (imported at the end of this module). ``bank=False`` methods
  keep no memory bank; ``phase_view=True`` (SimSiam) adds a third view per anchor, a window of the same
  trajectory and temporal-phase bucket (``phase.py``), so their objective sees 3B rows.

Where it runs (``cfg.train.device``: cpu / cuda / auto, bf16 autocast and channels-last on CUDA) and how a
step is split over ``torchrun`` ranks (DDP, one process per GPU, rank 0 writing every file) live in
``learning/device.py`` and ``learning/distributed.py``; on one CPU process the numbers are those of the
plain float32 path.

Per step: lambda_phys ramps linearly over ``warmup_epochs`` (the log's ``lambda_phys`` is the value at
the epoch's last step); the bank's masks are built before the batch is enqueued (after the step).
"""
from __future__ import annotations

import copy
import dataclasses
import hashlib
import json
import math
import sys
import time
from collections import defaultdict
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
import pandas as pd
import torch
from tqdm.auto import tqdm

from ..config import Config
from ..paths import atomic_path, read_json, relpath, write_json
from ..seeding import rng, seed_torch, torch_generator
from .bank import MemoryBank
from .device import autocast, cpu_state, resolve_device
from .distributed import Placement, is_main_process
from .model import PHARLEncoder
from .monitor import DimStd, collapse_report
from .objectives import Candidates, lambda_phys_at, pharl_objective
from .phase import phase_buckets, phase_partners
from .sampler import TrajectoryBatchSampler
from .views import ViewConfig, augment, to_model_input


class RunDirMismatch(RuntimeError):
    """The run directory belongs to another config/method/seed; it is never resumed silently."""


class NonFiniteLoss(FloatingPointError):
    """A loss term became NaN/inf; the message names the step, the term and the batch's window ids."""


# ------------------------------------------------------------------------------------------ methods
@dataclass(frozen=True)
class MethodSpec:
    """What a method switches on (the hook for the baselines of a later issue).

    ``objective`` (optional) replaces the PHARL objective. It is called with keyword arguments ``z``,
    ``p`` (2B, D) and ``h`` (2B, C) (normalised / pre-normalisation projections / backbone features of
    view 1 then view 2), ``traj``, ``label``, ``window`` (2B,), ``bank`` (:class:`Candidates`),
    ``tcfg``, ``lambda_phys``, ``spec``, ``extra`` and ``epoch`` (accept ``**_`` for forward
    compatibility), and returns ``(total, terms: dict[str, Tensor], stats: dict[str, int])``.
    ``build_extra(tcfg, model) -> nn.Module`` (optional) builds extra trained modules (e.g. a SimSiam
    predictor): optimised with the encoder, saved as ``extra`` in every checkpoint. With
    ``phase_view`` the rows are 3B (view 1, view 2, the phase-bucket partner's view); with
    ``bank=False`` the bank has no slots. An ``objective`` with a ``validate(spec)`` method is asked to
    refuse incompatible options when the spec is built (``baselines.common.Baseline.validate``).
    """

    name: str
    mask: bool = False          # Eq. (4)/(5) contact denominator mask in L_motion
    physics: bool = False       # Eq. (7) L_physics
    binary: bool = False        # physics positives: Head and Trunk grouped (pharl-binary)
    stratified: bool = False    # physics-stratified sampler
    var: bool = False           # variance regulariser
    var_on: str | None = None   # "p": pre-normalisation projections; "z": sqrt(D) * z; None: cfg.train.var_on
    form: str = "sum"           # InfoNCE form: "sum" (paper) or "out" (SupCon L_out)
    objective: Callable | None = None
    build_extra: Callable | None = None
    labels: str | None = None   # the label column it trains on (None: cfg.train.label_mode)
    trains: bool = True         # False: the seeded initial weights are the checkpoint (the `random` reference)
    needs_labels: bool = False  # its own objective reads the physics labels
    reference: bool = False     # a reference row that bounds the scale, not one of the paper's methods
    bank: bool = True           # reads the shared memory bank (False: no bank is kept, e.g. SimSiam)
    phase_view: bool = False    # a third view per anchor from its temporal-phase bucket (phase.py; SimSiam)

    def __post_init__(self):
        """Incompatible options raise here (an objective with ``validate(spec)`` checks its own)."""
        if self.form not in ("sum", "out"):
            raise ValueError(f"method {self.name!r}: form must be 'sum' or 'out', got {self.form!r}")
        if self.objective is not None and hasattr(self.objective, "validate"):
            self.objective.validate(self)

    @property
    def uses_labels(self) -> bool:
        return self.mask or self.physics or self.stratified or self.needs_labels

    def label_column(self, tcfg) -> str:
        """The ``windows.csv`` column this method trains on."""
        return self.labels or tcfg.label_mode

    def describe(self) -> dict:
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        for k in ("objective", "build_extra"):   # a callable object (a baseline) is described by its repr
            d[k] = None if d[k] is None else getattr(d[k], "__qualname__", None) or repr(d[k])
        for k in _LATE_FIELDS:   # fields added later enter only when set, so existing run hashes hold
            if d[k] == _LATE_FIELDS[k]:
                del d[k]
        return d


_LATE_FIELDS = {"bank": True, "phase_view": False, "labels": None, "trains": True, "needs_labels": False,
                "reference": False}
METHODS: dict[str, MethodSpec] = {}


def register_method(spec: MethodSpec) -> MethodSpec:
    METHODS[spec.name] = spec
    return spec


def get_method(name: str) -> MethodSpec:
    if name not in METHODS:
        raise KeyError(f"unknown method {name!r}; registered: {sorted(METHODS)}")
    return METHODS[name]


register_method(MethodSpec("pharl", mask=True, physics=True, binary=False, stratified=True, var=True))
register_method(MethodSpec("pharl-binary", mask=True, physics=True, binary=True, stratified=True, var=True))
# Table 3 ablations (paper §4.5): full PHARL trained on one other label source each (pharl-binary above is
# the fourth); every run is still scored against the fixed targets of pipeline.EVAL_TARGETS
for _mode in ("window", "continuation", "trajectory"):
    register_method(MethodSpec(f"pharl-{_mode}", mask=True, physics=True, stratified=True, var=True, labels=_mode))
register_method(MethodSpec("vanilla"))
# reference rows that bound the scale (docs/design.md §9): pharl-gt here, random and supervised in .references
register_method(MethodSpec("pharl-gt", mask=True, physics=True, stratified=True, var=True, labels="gt_union",
                           reference=True))


def _pharl(*, z, p, traj, label, window, bank, tcfg, lambda_phys, spec, **_):
    return pharl_objective(z, p, traj, label, window, bank, tau=tcfg.tau, tau_p=tcfg.tau_p, mask=spec.mask,
                           physics=spec.physics, binary=spec.binary, var=spec.var, lambda_phys=lambda_phys,
                           lambda_var=tcfg.lambda_var, form=spec.form, var_on=spec.var_on or tcfg.var_on)


# --------------------------------------------------------------------------------------------- data
@dataclass
class _Data:
    traj: np.ndarray        # (N,) int64 trajectory codes
    label: np.ndarray       # (N,) int64 physics labels (-1 unknown)
    window_ids: np.ndarray  # (N,) object, windows.csv window_id (for messages)
    train_rows: np.ndarray
    val_rows: np.ndarray
    phase: np.ndarray | None = None   # (N,) temporal-phase bucket (phase_view methods only)


def _prepare(cfg: Config, clips, windows: pd.DataFrame, spec: MethodSpec) -> _Data:
    w = windows.reset_index(drop=True)
    if len(w) != len(clips):
        raise ValueError(f"clips has {len(clips)} rows but windows has {len(w)} (row i must be window i)")
    for col in ("split", "traj_id"):
        if col not in w.columns:
            raise ValueError(f"windows has no '{col}' column")
    traj, _ = pd.factorize(w["traj_id"].astype(str), sort=True)
    mode = spec.label_column(cfg.train)
    if mode in w.columns:
        label = pd.to_numeric(w[mode], errors="coerce").fillna(-1).astype(np.int64).to_numpy()
    elif spec.uses_labels:
        raise ValueError(f"method {spec.name!r} needs physics labels but windows has no '{mode}' column")
    else:
        label = np.full(len(w), -1, np.int64)
    wid = (w["window_id"] if "window_id" in w.columns else pd.Series(np.arange(len(w)))).to_numpy()
    split = w["split"].astype(str).to_numpy()
    train_rows, val_rows = np.flatnonzero(split == "train"), np.flatnonzero(split == "val")
    if len(train_rows) == 0:
        raise ValueError("windows has no 'train' split rows")
    phase = phase_buckets(w) if spec.phase_view else None
    return _Data(traj.astype(np.int64), label, wid, train_rows, val_rows, phase)


def method_view(cfg: Config, spec: MethodSpec) -> Config:
    """``cfg`` with the train settings ``spec`` never reads set to their defaults, so they key no run of it
    (a method without the variance term does not retrain when ``train.var_on`` changes)."""
    if spec.var or cfg.train.var_on == "p":
        return cfg
    out = copy.deepcopy(cfg)
    out.train.var_on = "p"
    return out


def run_hash(cfg: Config, spec: MethodSpec, seed: int, clips, windows: pd.DataFrame) -> str:
    """Hash of everything a run's numbers depend on (train/clips/windows config, method, seed, data)."""
    cfg = method_view(cfg, spec)
    train = dataclasses.asdict(cfg.train)
    train.pop("seeds", None)
    for k in ("num_threads", "device", "amp", "channels_last"):   # where it runs, not what it learns
        train.pop(k, None)
    w = windows.reset_index(drop=True)
    cols = [c for c in ("window_id", "traj_id", "split", spec.label_column(cfg.train)) if c in w.columns]
    data_sig = hashlib.sha256(w[cols].astype(str).to_csv(index=False).encode()).hexdigest()[:16]
    payload = {"train": train, "clips": dataclasses.asdict(cfg.clips), "windows": dataclasses.asdict(cfg.windows),
               "method": spec.describe(), "seed": int(seed), "clips_shape": list(np.shape(clips)), "data": data_sig}
    return hashlib.sha256(json.dumps(payload, sort_keys=True, default=str).encode()).hexdigest()[:12]


def _meta(rows: np.ndarray, data: _Data) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(traj, label, window) codes (B,) of a batch; the window code is the clip row index."""
    return (torch.from_numpy(data.traj[rows]), torch.from_numpy(data.label[rows]),
            torch.from_numpy(rows.astype(np.int64)))


def make_views(clips, rows: np.ndarray, g: torch.Generator, view_cfg: ViewConfig,
               third: np.ndarray | None = None) -> torch.Tensor:
    """Memmap read + two augmented views (as ``views.two_views``, stacked): (2B, F, 3, H, W). With a
    partner table ``third`` (N,) (:func:`phase.phase_partners`) a view of each anchor's partner window
    is appended: (3B, F, 3, H, W)."""
    x = torch.from_numpy(np.ascontiguousarray(clips[rows]))                # (B, F, H, W, 3) uint8
    xs = [x, x] if third is None else [x, x, torch.from_numpy(np.ascontiguousarray(clips[third[rows]]))]
    return augment(torch.cat(xs), g, view_cfg)                             # (2B|3B, F, 3, H, W): view 1, view 2(, 3)


def iter_views(batches, clips, g: torch.Generator, view_cfg: ViewConfig, prefetch: bool = False,
               third: np.ndarray | None = None, make=None):
    """Yield ``(rows, views)`` per batch; with ``prefetch`` one worker thread prepares the next batch's
    views while the current step runs. The worker consumes ``g`` strictly in batch order, so the views
    are identical with and without prefetching. ``make`` replaces :func:`make_views` (a rank's slice)."""
    build = make or make_views
    if not prefetch:
        for rows in batches:
            yield rows, build(clips, rows, g, view_cfg, third)
        return
    with ThreadPoolExecutor(max_workers=1) as pool:
        fut = pool.submit(build, clips, batches[0], g, view_cfg, third) if len(batches) else None
        for i, rows in enumerate(batches):
            views = fut.result()
            if i + 1 < len(batches):
                fut = pool.submit(build, clips, batches[i + 1], g, view_cfg, third)
            yield rows, views


def draw_third(spec: MethodSpec, data: _Data, rows: np.ndarray, seed: int, *key) -> np.ndarray | None:
    """The phase-bucket partner table of ``rows`` for a ``phase_view`` method (None otherwise)."""
    if not spec.phase_view:
        return None
    return phase_partners(rows, data.traj, data.phase, rng(seed, "phase-view", *key))


def loss_on_views(model: PHARLEncoder, views: torch.Tensor, rows: np.ndarray, data: _Data, bank: Candidates | None,
                  spec: MethodSpec, tcfg, lambda_phys: float, extra=None, epoch: int = 0,
                  third: np.ndarray | None = None, place: Placement | None = None):
    """Encoder + objective on stacked views (2B, F, 3, H, W) (3B with a partner table ``third``; with
    ``place``: this rank's (2b|3b, ...) slice, encoded on its device and gathered to the whole batch;
    ``learning/distributed.py``).

    Returns ``(total, terms, stats, z, (traj, label, window))``."""
    meta = [_meta(rows, data)] * 2 + ([] if third is None else [_meta(third[rows], data)])
    traj, label, window = (torch.cat(t) for t in zip(*meta))               # (VB,) each, V = 2 or 3
    if place is None:
        h, p, z = model.project(views)                                     # (VB, C), (VB, D), (VB, D)
    else:
        h, p, z = place.project(model, views, len(rows))                   # (VB, .) whole batch
        traj, label, window = place.to_device(traj, label, window)
    objective = spec.objective or _pharl
    total, terms, stats = objective(z=z, p=p, h=h, traj=traj, label=label, window=window, bank=bank, tcfg=tcfg,
                                    lambda_phys=lambda_phys, spec=spec, extra=extra, epoch=epoch)
    return total, terms, stats, z, (traj, label, window)


def forward_loss(model: PHARLEncoder, clips, rows: np.ndarray, data: _Data, bank: Candidates | None,
                 g: torch.Generator, spec: MethodSpec, tcfg, lambda_phys: float, view_cfg: ViewConfig,
                 extra=None, epoch: int = 0, third: np.ndarray | None = None, place: Placement | None = None):
    """Sample -> two (or three) views -> encoder -> objective (no prefetching). Returns as :func:`loss_on_views`."""
    views = (make_views(clips, rows, g, view_cfg, third) if place is None
             else place.make_views(clips, rows, g, view_cfg, third))
    return loss_on_views(model, views, rows, data, bank, spec, tcfg, lambda_phys, extra, epoch, third, place)


def _check_finite(total, terms, step: int, epoch: int, rows: np.ndarray, data: _Data, where: str = "training") -> None:
    for name, val in list(terms.items()) + [("total", total)]:
        if not bool(torch.isfinite(val.detach()).all()):
            ids = [str(i) for i in data.window_ids[rows]]
            at = f"step {step}" if where == "training" else "a validation batch"
            raise NonFiniteLoss(f"non-finite {where} loss at {at} (epoch {epoch}): term '{name}' = "
                                f"{float(val.detach())}; batch window ids: {ids}")


# ----------------------------------------------------------------------------------------- training
def _save(obj, path: Path) -> None:
    """Rank 0 writes (atomically, every tensor on the CPU: checkpoints load on any device)."""
    if not is_main_process():
        return
    with atomic_path(path) as tmp:
        torch.save(cpu_state(obj), tmp)


def _log(path: Path, record: dict) -> None:
    if not is_main_process():
        return
    with open(path, "a") as fh:
        fh.write(json.dumps(record, sort_keys=True, default=str) + "\n")


def _validate(model, clips, batches, data, bank: MemoryBank, spec, cfg, seed, view_cfg, epoch: int,
              extra=None, place: Placement | None = None) -> dict:
    if not batches:
        return {}
    was_training = model.training
    model.eval()
    if extra is not None:
        extra.eval()
    g = torch_generator(seed, "val-views")   # the same views every epoch
    third = draw_third(spec, data, data.val_rows, seed, "val")   # the same partners every epoch
    sums, z_std = defaultdict(float), DimStd()
    with torch.no_grad(), bank.frozen():
        cands = bank.candidates() if place is None else place.candidates(bank.candidates())
        for rows in batches:
            total, terms, stats, z, _ = forward_loss(model, clips, rows, data, cands, g, spec, cfg.train,
                                                     cfg.train.lambda_phys, view_cfg, extra, epoch, third, place)
            _check_finite(total, terms, -1, epoch, rows, data, where="validation")
            z_std.update(z)
            sums["val_loss"] += float(total)
            for k, v in terms.items():
                sums[f"val_{k}"] += float(v)
    model.train(was_training)
    if extra is not None:
        extra.train(was_training)
    return {**{k: v / len(batches) for k, v in sums.items()}, "val_z_std": z_std.value()}


def _model_file(model, extra=None, **info) -> dict:
    return {"model": model.state_dict(), "extra": {} if extra is None else extra.state_dict(),
            "width_mult": float(model.width_mult), "embed_dim": int(model.embed_dim), **info}


def make_optimizer(model: PHARLEncoder, tcfg, extra=None) -> torch.optim.AdamW:
    """AdamW at ``tcfg.lr`` / ``tcfg.weight_decay`` over the encoder (and ``extra``) parameters
    (fused kernel: one elementwise pass, deterministic)."""
    params = list(model.parameters()) + ([] if extra is None else list(extra.parameters()))
    try:
        return torch.optim.AdamW(params, lr=tcfg.lr, weight_decay=tcfg.weight_decay, fused=True)
    except (RuntimeError, TypeError):   # builds without the fused CPU kernel
        return torch.optim.AdamW(params, lr=tcfg.lr, weight_decay=tcfg.weight_decay, foreach=True)


def train_run(cfg: Config, clips, windows: pd.DataFrame, method: str, seed: int, run_dir: Path, *,
              stop_after_epoch: int | None = None, progress: bool = True,
              view_cfg: ViewConfig = ViewConfig(), prefetch: bool = False, device: str | None = None) -> dict:
    """Train (or resume, or return the finished result of) one run; see the module docstring.

    ``clips``: (N, F, H, W, 3) uint8 (e.g. ``np.load(..., mmap_mode="r")``); ``windows``: N rows with
    ``split``, ``traj_id`` and the ``cfg.train.label_mode`` column. ``stop_after_epoch`` ends the call
    after that many epochs, as a kill would (used by the resume test). ``prefetch`` prepares the next
    batch's views in a worker thread (same numbers either way; off by default: on a 2-core machine the
    worker competes with the encoder's intra-op threads and slows steps down). ``device`` overrides
    ``cfg.train.device`` (``learning/device.py``). Inside a ``torch.distributed`` process group (torchrun)
    every rank calls this with the same arguments; ``learning/distributed.py`` says how a step is split.
    """
    spec = get_method(method)
    tcfg = cfg.train
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    data = _prepare(cfg, clips, windows, spec)
    place = Placement.for_run(tcfg, device)
    chash = run_hash(cfg, spec, seed, clips, windows)
    info_path, ckpt_path, log_path = run_dir / "run.json", run_dir / "checkpoint.pt", run_dir / "log.jsonl"
    if info_path.exists():
        stored = read_json(info_path)
        if stored.get("config_hash") != chash:
            raise RunDirMismatch(
                f"{run_dir}: run directory was made by config hash {stored.get('config_hash')} "
                f"(method {stored.get('method')!r}, seed {stored.get('seed')}); this call has hash {chash} "
                f"(method {method!r}, seed {seed}). Refusing to resume it: use another run_dir or delete it.")
    elif place.is_main:
        write_json(info_path, {"config_hash": chash, "method": method, "seed": int(seed), "spec": spec.describe(),
                               "config": cfg.to_dict(), "argv": list(sys.argv)})
    result_path = run_dir / "result.json"
    if result_path.exists() and (run_dir / "final.pt").exists():
        return read_json(result_path)

    seed_torch(seed, tcfg.num_threads)
    model = PHARLEncoder(tcfg.width_mult, tcfg.embed_dim)
    if not spec.trains:                       # a reference without training: its initial weights
        for name in ("best.pt", "final.pt"):
            _save(_model_file(model, epoch=-1, val_loss=float("nan"), config_hash=chash, method=method,
                              seed=int(seed)), run_dir / name)
        result = {"status": "done", "method": method, "seed": int(seed), "config_hash": chash,
                  "run_dir": relpath(run_dir), "epochs": 0, "best_epoch": -1, "history": [],
                  "best": "best.pt", "final": "final.pt"}
        if place.is_main:
            write_json(result_path, result)
        return result
    model = place.prepare(model)
    extra = spec.build_extra(tcfg, model) if spec.build_extra is not None else None
    if extra is not None:
        extra = extra.to(place.device)
    opt = make_optimizer(model, tcfg, extra)
    bank = MemoryBank(tcfg.bank_size if spec.bank else 0, tcfg.embed_dim)
    st = {"epoch": 0, "step": 0, "best_val": math.inf, "best_epoch": -1, "history": []}
    if ckpt_path.exists():
        ck = torch.load(ckpt_path, map_location="cpu", weights_only=True)
        if ck["config_hash"] != chash:
            raise RunDirMismatch(f"{ckpt_path}: checkpoint hash {ck['config_hash']} != {chash}")
        model.load_state_dict(ck["model"])
        if extra is not None:
            extra.load_state_dict(ck["extra"])
        opt.load_state_dict(ck["optimizer"])
        bank.load_state_dict(ck["bank"])
        torch.set_rng_state(ck["torch_rng"])
        st = {k: ck[k] for k in st}
        _log(log_path, {"event": "resume", "epoch": st["epoch"], "step": st["step"], "argv": list(sys.argv),
                        "placement": place.describe()})
    else:
        _log(log_path, {"event": "start", "config_hash": chash, "method": method, "seed": int(seed),
                        "spec": spec.describe(), "config": cfg.to_dict(), "argv": list(sys.argv),
                        "placement": place.describe()})
    place.wrap(model)
    place.clear_failures(run_dir)

    labels = data.label
    train_s = TrajectoryBatchSampler(data.train_rows, data.traj[data.train_rows], labels[data.train_rows],
                                     batch_size=tcfg.batch_size, seed=seed, stratified=spec.stratified, key="train")
    val_batches = (TrajectoryBatchSampler(data.val_rows, data.traj[data.val_rows], labels[data.val_rows],
                                          batch_size=tcfg.batch_size, seed=seed, stratified=spec.stratified,
                                          key="val").batches(0) if len(data.val_rows) else [])
    steps_per_epoch = len(train_s)
    bar = tqdm(total=tcfg.epochs * steps_per_epoch, initial=st["step"], disable=not (progress and place.is_main),
               leave=False,
               mininterval=1.0, desc=f"{method} seed {seed}", unit="step")
    model.train()
    try:
        for epoch in range(st["epoch"], tcfg.epochs):
            t0 = time.perf_counter()
            g = torch_generator(seed, "views", epoch)
            sums, counts, n_win, z_std = defaultdict(float), defaultdict(int), 0, DimStd()
            lam = 0.0
            third = draw_third(spec, data, data.train_rows, seed, "train", epoch)
            for rows, views in iter_views(train_s.batches(epoch), clips, g, view_cfg, prefetch, third,
                                          place.make_views):
                step = st["step"]
                lam = lambda_phys_at(step, steps_per_epoch, tcfg.lambda_phys, tcfg.warmup_epochs)
                cands = place.candidates(bank.candidates())
                total, terms, stats, z, (traj, label, window) = loss_on_views(
                    model, views, rows, data, cands, spec, tcfg, lam, extra, epoch, third, place)
                _check_finite(total, terms, step, epoch, rows, data)
                opt.zero_grad(set_to_none=True)
                total.backward()
                place.after_backward(extra)
                opt.step()
                bank.enqueue(*(t.detach().cpu() for t in (z, traj, label, window)))   # after the masks and the step
                z_std.update(z)
                st["step"] += 1
                n_win += len(rows)
                sums["loss"] += float(total.detach())
                for k, v in terms.items():
                    sums[k] += float(v.detach())
                for k, v in stats.items():
                    counts[k] += int(v)
                bar.update(1)
                bar.set_postfix(loss=f"{float(total.detach()):.3f}", refresh=False)
            n_b = max(1, steps_per_epoch)
            rec = {"epoch": epoch, "step": st["step"], **{k: v / n_b for k, v in sums.items()}, **dict(counts),
                   "lr": opt.param_groups[0]["lr"], "lambda_phys": lam, "bank_fill": len(bank),
                   "z_std": z_std.value()}   # collapse monitor (monitor.py)
            val = _validate(model, clips, val_batches, data, bank, spec, cfg, seed, view_cfg, epoch, extra, place)
            rec.update(val if val else {"val_loss": rec["loss"], "val_source": "train", "val_z_std": rec["z_std"]})
            rec["time_s"] = time.perf_counter() - t0
            rec["windows_per_s"] = n_win / max(rec["time_s"], 1e-9)
            st["history"].append(rec)
            st["epoch"] = epoch + 1
            if rec["val_loss"] < st["best_val"]:
                st["best_val"], st["best_epoch"] = float(rec["val_loss"]), epoch
                _save(_model_file(model, extra, epoch=epoch, val_loss=float(rec["val_loss"]), config_hash=chash,
                                  method=method, seed=int(seed), val_z_std=rec["val_z_std"]), run_dir / "best.pt")
            _save({"model": model.state_dict(), "extra": {} if extra is None else extra.state_dict(),
                   "optimizer": opt.state_dict(), "bank": bank.state_dict(),
                   "torch_rng": torch.get_rng_state(), "config_hash": chash, **st}, ckpt_path)
            _log(log_path, rec)
            if stop_after_epoch is not None and st["epoch"] >= stop_after_epoch and st["epoch"] < tcfg.epochs:
                return {"status": "stopped", "epoch": st["epoch"], "run_dir": relpath(run_dir)}
    except NonFiniteLoss as err:
        _log(log_path, {"event": "non_finite", "message": str(err)})
        raise
    except Exception as err:
        if place.ctx is None:
            raise
        new = place.failed(run_dir, err, f"epoch {st['epoch']} step {st['step']}", st["epoch"])
        if new is err:
            raise
        raise new from err
    finally:
        bar.close()

    last = st["history"][-1]
    _save(_model_file(model, extra, epoch=tcfg.epochs - 1, val_loss=float(last["val_loss"]), config_hash=chash,
                      method=method, seed=int(seed)), run_dir / "final.pt")
    result = {"status": "done", "method": method, "seed": int(seed), "config_hash": chash,
              "run_dir": relpath(run_dir), "epochs": tcfg.epochs, "best_epoch": st["best_epoch"],
              "best_val_loss": st["best_val"], "final_val_loss": float(last["val_loss"]), "history": st["history"],
              "best": "best.pt", "final": "final.pt",   # checkpoint files inside run_dir
              "collapse": collapse_report(st["history"], st["best_epoch"], tcfg.embed_dim)}
    if place.is_main:
        write_json(result_path, result)
    return result


# ---------------------------------------------------------------------------------------- inference
def load_encoder(path: Path | str, device: str = "cpu") -> PHARLEncoder:
    """Rebuild the encoder stored in ``best.pt`` / ``final.pt`` (``weights_only=True``) on ``device``
    (a checkpoint written on a GPU loads on a CPU machine: tensors are mapped to ``device``)."""
    dev = resolve_device(device)
    ck = torch.load(path, map_location=dev, weights_only=True)
    model = PHARLEncoder(ck["width_mult"], ck["embed_dim"]).to(dev)
    model.load_state_dict(ck["model"])
    return model.eval()


@torch.no_grad()
def embed(model: PHARLEncoder, clips, batch_size: int = 64, device: str | None = None, amp: bool = True) -> np.ndarray:
    """Embeddings (N, D) float32 of uint8 clips (N, F, H, W, 3): eval mode, no augmentation.

    ``device`` (default: where ``model`` is): on CUDA the uint8 batch is pinned, copied and normalised
    on the GPU, channels-last, under bf16 autocast when ``amp``; the unit norm is taken in float32."""
    from .device import amp_dtype, to_device

    dev = next(model.parameters()).device if device is None else resolve_device(device)
    was_training = model.training
    model.eval()
    out = []
    if dev.type == "cpu":
        for i in range(0, len(clips), batch_size):
            x = to_model_input(np.asarray(clips[i:i + batch_size]))        # (b, F, 3, H, W)
            out.append(model(x).numpy())                                   # (b, D)
    else:
        model.to(dev)
        dtype = amp_dtype(dev, amp)
        for i in range(0, len(clips), batch_size):
            x = to_device(torch.from_numpy(np.ascontiguousarray(clips[i:i + batch_size])), dev)  # (b, F, H, W, 3)
            with autocast(dev, dtype):
                p = model.project(x.permute(0, 1, 4, 2, 3))[1]             # (b, D): NHWC frames, uint8 in
            out.append(torch.nn.functional.normalize(p.float(), dim=1).cpu().numpy())
    model.train(was_training)
    if not out:
        return np.zeros((0, model.embed_dim), np.float32)
    return np.concatenate(out).astype(np.float32, copy=False)


from . import baselines  # noqa: E402,F401  (registers the §4.3 baselines; needs MethodSpec above)
