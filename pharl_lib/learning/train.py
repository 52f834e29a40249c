"""Paper §3.5 / §4.4 trainer: one (method, seed) run on the windows' memory-mapped clips.

``train_run(cfg, clips, windows, method, seed, run_dir)`` trains a :class:`PHARLEncoder` with AdamW at
``cfg.train.lr`` for ``cfg.train.epochs`` epochs and writes into ``run_dir``:

- ``run.json``: config hash, method, seed, full config, argv (written once; a later call whose config
  hash differs raises :class:`RunDirMismatch` instead of resuming);
- ``log.jsonl``: a ``start``/``resume`` line, then one line per epoch (each loss term, validation loss
  and terms, lr, lambda_phys, skipped anchors, time, windows/s, the collapse monitor ``z_std`` /
  ``val_z_std``: mean per-dimension std of the normalised embedding, ``monitor.py``, and for a method
  with L_physics its chance value ``physics_chance`` / ``val_physics_chance`` on the epoch's own batches
  and bank, ``objectives.physics_chance``; :func:`physics_chance_replay` recomputes it for older runs);
- ``checkpoint.pt`` (every epoch: model, optimizer, bank, torch RNG state, counters, history), so a
  killed run resumes at the last finished epoch and continues identically (all randomness is derived
  per epoch from ``(seed, epoch)``);
- ``best.pt`` (minimum validation loss, or the last epoch with ``train.checkpoint = "last_epoch"``) and ``final.pt``: ``{"model": state_dict, ...}`` plain data,
  loadable with ``torch.load(..., weights_only=True)``; ``result.json`` (with ``collapse``: the
  monitor at the selected and final epochs beside the healthy 1/sqrt(D)).

Validation (split ``val``) runs every epoch in eval mode, with the bank frozen (read, never written),
a fixed sampler order and fixed augmentation generator, and the full ``lambda_phys`` (not the warm-up
value), so validation losses of different epochs are comparable for checkpoint selection.

Methods are :class:`~.methods.MethodSpec` rows of :data:`.methods.METHODS` (or an ad-hoc spec passed
as ``method``); the PHARL objective (``objectives.pharl_objective``) runs for a spec without its own
``objective``. The windows' codes and splits are ``learning/run_data.py``; one step (views, encoder,
objective, backward, AdamW, bank) is ``learning/step.py``. Loading a checkpoint and embedding clips with
it is ``inference.py``.

Where it runs (``cfg.train.device``: cpu / cuda / auto; bf16 autocast on CUDA; channels-last on CUDA and
on the CPU; the process-wide CPU settings of ``device.configure_host``) and how a step is split over
``torchrun`` ranks (DDP, one process per GPU, rank 0 writing every file) live in ``learning/device.py``
and ``learning/distributed.py``; on the CPU the numbers are float32, equal to the NCHW path's to round-off.

Per step (``step.train_step``): lambda_phys ramps linearly over ``warmup_epochs`` (the log's ``lambda_phys``
is the value at the epoch's last step); the bank's masks are built before the batch is enqueued (after the
step).

A spec's hooks (``methods.MethodSpec``): its pinned or derived train settings are applied first
(:func:`method_config`, also what :func:`method_view` keys); its own projection head replaces the shared
one (``baselines/heads.py``; recorded as ``head`` in ``best.pt`` / ``final.pt``); with ``momentum > 0`` an EMA
key encoder is kept beside the encoder (``step.py``; ``key_model`` in ``checkpoint.pt``, so a resumed run
continues identically); an objective's ``first_selectable_epoch`` keeps earlier epochs out of ``best.pt``.
"""
from __future__ import annotations

import copy
import dataclasses
import json
import math
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import pandas as pd
import torch
from tqdm.auto import tqdm

from ..config import Config, TrainConfig, hashed_fields
from ..errors import PharlError
from ..keys import digest
from ..paths import atomic_path, read_json, relpath, write_json
from ..seeding import seed_torch, torch_generator
from .bank import MemoryBank
from .baselines.common import METHOD_TRAIN_FIELDS
from .baselines.heads import set_head
from .device import configure_host, cpu_state
from .distributed import Placement, is_main_process
from .methods import MethodSpec, get_method
from .model import PHARLEncoder
from .monitor import DimStd, collapse_report
from .objectives import lambda_phys_at
from .run_data import RunData, batch_meta, draw_third, prepare_data
from .sampler import TrajectoryBatchSampler
from .step import (NonFiniteLoss, chance_of, check_finite, forward_loss, has_physics_term, iter_views, momentum_copy,
                   train_step)
from .views import ViewConfig


class RunDirMismatch(PharlError, RuntimeError):
    """The run directory belongs to another config/method/seed; it is never resumed silently."""


# ------------------------------------------------------------------------------ what a run reads
def method_config(cfg: Config, spec: MethodSpec) -> Config:
    """``cfg`` as ``spec`` trains: with the train settings the method pins or derives from its own
    (:meth:`MethodSpec.train_settings`: ``pharl-paper``'s physics settings, Barlow Twins' D and B).
    ``cfg`` itself when they change nothing."""
    settings = spec.train_settings(cfg.train)
    if all(getattr(cfg.train, k) == v for k, v in settings.items()):
        return cfg
    out = copy.deepcopy(cfg)
    for k, v in settings.items():
        setattr(out.train, k, v)
    return out


def method_view(cfg: Config, spec: MethodSpec) -> Config:
    """:func:`method_config` with the train settings ``spec`` never reads set to their defaults, so they key
    no run of it (a method without the variance term does not retrain when ``train.var_on`` changes), and,
    for a spec using a trainer hook added after the first runs (``MethodSpec.uses_hooks``), the digest of
    its description in ``train.spec_key``, so that its runs have a folder of their own."""
    cfg = method_config(cfg, spec)
    reads = getattr(spec.objective, "reads_train", ())
    unread = {k: getattr(TrainConfig(), k) for k in METHOD_TRAIN_FIELDS if k not in reads}
    described = json.dumps(spec.describe(), sort_keys=True, default=str)
    unread["spec_key"] = digest(described, n=16) if spec.uses_hooks else ""
    if not spec.var:
        unread["var_on"] = "p"
    if not has_physics_term(spec):            # the physics term's settings (their dataclass defaults)
        defaults = TrainConfig()
        unread.update({k: getattr(defaults, k) for k in ("phys_form", "phys_anchors", "tau_p", "lambda_phys",
                                                                 "warmup_epochs")})
    if spec.objective is not None:            # its own objective: no Eq. 1/5 trajectory positives
        unread["traj_pos_dt_s"] = 0.0
    if all(getattr(cfg.train, k) == v for k, v in unread.items()):
        return cfg
    out = copy.deepcopy(cfg)
    for k, v in unread.items():
        setattr(out.train, k, v)
    return out


def run_hash(cfg: Config, spec: MethodSpec, seed: int, clips, windows: pd.DataFrame, init: str | None = None) -> str:
    """Hash of everything a run's numbers depend on (train/clips/windows config, method, seed, data, and the
    identity ``init`` of the weights it starts from, when they are not its seed's)."""
    cfg = method_view(cfg, spec)
    # where and how fast it runs (config.NOT_HASHED: threads, device, layout, allocator) is not what it learns
    train = {k: v for k, v in hashed_fields(dataclasses.asdict(cfg.train)).items() if k != "seeds"}
    w = windows.reset_index(drop=True)
    cols = [c for c in ("window_id", "traj_id", "split", spec.label_column(cfg.train)) if c in w.columns]
    data_sig = digest(w[cols].astype(str).to_csv(index=False), n=16)
    payload = {"train": train, "clips": hashed_fields(dataclasses.asdict(cfg.clips)), "windows": dataclasses.asdict(cfg.windows),
               "method": spec.describe(), "seed": int(seed), "clips_shape": list(np.shape(clips)), "data": data_sig}
    if init is not None:
        payload["init"] = str(init)
    return digest(json.dumps(payload, sort_keys=True, default=str))


def lr_at(step: int, total_steps: int, tcfg) -> float:
    """The learning rate of optimiser step ``step`` (0-based) of ``total_steps``: a linear warm-up over
    ``lr_warmup_frac`` of the steps to ``lr``, then ``lr`` (``lr_schedule="constant"``) or a cosine decay
    towards 0 at the last step (``"cosine"``)."""
    warm = int(round(tcfg.lr_warmup_frac * total_steps))
    if step < warm:
        return tcfg.lr * (step + 1) / warm
    if tcfg.lr_schedule == "constant":
        return float(tcfg.lr)
    progress = (step - warm) / max(1, total_steps - warm)
    return float(tcfg.lr) * 0.5 * (1.0 + math.cos(math.pi * progress))


def physics_chance_replay(cfg: Config, windows: pd.DataFrame, method: str | MethodSpec, seed: int) -> list[dict]:
    """The chance value of L_physics (``objectives.physics_chance``) a run of ``(method, seed)`` met, per
    epoch, without clips or a model: its sampler's batches replayed in order, the bank filled with their
    metadata as the trainer fills it (2 views per window, FIFO of ``train.bank_size`` slots), validation
    batches against the bank as the epoch left it. Returns one record per epoch, ``{"epoch",
    "physics_chance", "val_physics_chance"}``, averaged over steps as the log averages ``physics`` and
    ``val_physics``: the values ``train_run`` logs, for runs cached before it logged them. Empty for a
    method without the physics term."""
    spec = method if isinstance(method, MethodSpec) else get_method(method)
    if not has_physics_term(spec):
        return []
    cfg = method_config(cfg, spec)            # pharl-paper's pinned physics settings
    tcfg = cfg.train
    data = prepare_data(cfg, None, windows, spec)
    sampler = TrajectoryBatchSampler(data.train_rows, data.traj[data.train_rows], data.label[data.train_rows],
                                     batch_size=tcfg.batch_size, seed=seed, stratified=spec.stratified, key="train")
    val_batches = (TrajectoryBatchSampler(data.val_rows, data.traj[data.val_rows], data.label[data.val_rows],
                                          batch_size=tcfg.batch_size, seed=seed, stratified=spec.stratified,
                                          key="val").batches(0) if len(data.val_rows) else [])
    bank = MemoryBank(tcfg.bank_size if spec.bank else 0, 1)                # metadata only: 1-d dummy slots
    out = []
    for epoch in range(tcfg.epochs):
        batches, total = sampler.batches(epoch), 0.0
        for rows in batches:
            meta = [torch.cat([t, t]) for t in batch_meta(rows, data)]      # (2B,) each: view 1, view 2
            total += chance_of(spec, meta, bank.candidates(), tcfg)
            bank.enqueue(torch.zeros(len(meta[0]), 1), *meta)
        cands = bank.candidates()
        val = [chance_of(spec, [torch.cat([t, t]) for t in batch_meta(rows, data)], cands, tcfg)
               for rows in val_batches]
        out.append({"epoch": epoch, "physics_chance": total / max(1, len(batches)),
                    "val_physics_chance": float(np.mean(val)) if val else None})
    return out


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


def _validate(model, clips, batches, data: RunData, bank: MemoryBank, spec, cfg, seed, view_cfg, epoch: int,
              extra, place: Placement, key_model=None) -> dict:
    if not batches:
        return {}
    was_training = model.training
    model.eval()
    for m in (extra, key_model):
        if m is not None:
            m.eval()
    g = torch_generator(seed, "val-views")   # the same views every epoch
    third = draw_third(spec, data, data.val_rows, seed, "val")   # the same partners every epoch
    sums, z_std = defaultdict(float), DimStd()
    with torch.no_grad(), bank.frozen():
        cands = place.candidates(bank.candidates())
        for rows in batches:
            total, terms, stats, z, meta = forward_loss(model, clips, rows, data, cands, g, spec, cfg.train,
                                                        cfg.train.lambda_phys, view_cfg, extra, epoch, third,
                                                        place=place, key_model=key_model)
            check_finite(total, terms, -1, epoch, rows, data, where="validation")
            z_std.update(z)
            chance = chance_of(spec, meta, cands, cfg.train)
            if chance is not None:
                sums["val_physics_chance"] += chance
            sums["val_loss"] += float(total)
            for k, v in terms.items():
                sums[f"val_{k}"] += float(v)
    model.train(was_training)
    for m in (extra, key_model):
        if m is not None:
            m.train(was_training)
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


def train_run(cfg: Config, clips, windows: pd.DataFrame, method: str | MethodSpec, seed: int, run_dir: Path, *,
              stop_after_epoch: int | None = None, progress: bool = True,
              view_cfg: ViewConfig = ViewConfig(), prefetch: bool = False, device: str | None = None,
              init: tuple | None = None) -> dict:
    """Train (or resume, or return the finished result of) one run; see the module docstring.

    ``init = (checkpoint path, identity)`` starts from another run's weights (``best.pt`` / ``final.pt``: its
    encoder, and its extra head where the shapes match) instead of the seed's initial ones: fine-tuning. The
    identity (e.g. the source run's config hash and checkpoint) keys this run.

    ``method``: a name of :data:`.methods.METHODS` or a :class:`~.methods.MethodSpec` (an ad-hoc method).
    ``clips``: (N, F, H, W, 3) uint8 (e.g. ``np.load(..., mmap_mode="r")``); ``windows``: N rows with
    ``split``, ``traj_id`` and the ``cfg.train.label_mode`` column. ``stop_after_epoch`` ends the call
    after that many epochs, as a kill would (used by the resume test). ``prefetch`` prepares the next
    batch's views in a worker thread (same numbers either way; off by default: on a 2-core machine the
    worker competes with the encoder's intra-op threads and slows steps down). ``device`` overrides
    ``cfg.train.device`` (``learning/device.py``). Inside a ``torch.distributed`` process group (torchrun)
    every rank calls this with the same arguments; ``learning/distributed.py`` says how a step is split.
    """
    spec = method if isinstance(method, MethodSpec) else get_method(method)
    method = spec.name
    cfg = method_config(cfg, spec)            # the settings the method pins or derives (cfg itself for most)
    tcfg = cfg.train
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    data = prepare_data(cfg, clips, windows, spec)
    place = Placement.for_run(tcfg, device)
    chash = run_hash(cfg, spec, seed, clips, windows, None if init is None else init[1])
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
    host = configure_host(tcfg)               # process-wide CPU speed settings (the same numbers either way)
    model = set_head(PHARLEncoder(tcfg.width_mult, tcfg.embed_dim), spec.head)   # spec.head None: the shared MLP
    head = {} if spec.head is None else {"head": spec.head}                       # recorded for load_encoder
    if not spec.trains:                       # a reference without training: its initial weights
        for name in ("best.pt", "final.pt"):
            _save(_model_file(model, epoch=-1, val_loss=float("nan"), config_hash=chash, method=method,
                              seed=int(seed), **head), run_dir / name)
        result = {"status": "done", "method": method, "seed": int(seed), "config_hash": chash,
                  "run_dir": relpath(run_dir), "epochs": 0, "best_epoch": -1, "history": [],
                  "best": "best.pt", "final": "final.pt"}
        if place.is_main:
            write_json(result_path, result)
        return result
    start = torch.load(init[0], map_location="cpu", weights_only=True) if init is not None else None
    if start is not None:
        model.load_state_dict(start["model"])
    model = place.prepare(model)
    extra = spec.build_extra(tcfg, model) if spec.build_extra is not None else None
    if extra is not None:
        extra = extra.to(place.device)
        if start is not None and start.get("extra"):
            own = extra.state_dict()
            if all(k in own and own[k].shape == v.shape for k, v in start["extra"].items()):
                extra.load_state_dict(start["extra"])
    opt = make_optimizer(model, tcfg, extra)
    bank = MemoryBank(tcfg.bank_size if spec.bank else 0, tcfg.embed_dim)
    key_model = momentum_copy(model) if spec.momentum > 0 else None   # EMA key encoder (step.py)
    select_from = getattr(spec.objective, "first_selectable_epoch", lambda epochs: 0)(tcfg.epochs)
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
        if key_model is not None:
            key_model.load_state_dict(ck["key_model"])
        torch.set_rng_state(ck["torch_rng"])
        st = {k: ck[k] for k in st}
        _log(log_path, {"event": "resume", "epoch": st["epoch"], "step": st["step"], "argv": list(sys.argv),
                        "placement": {**place.describe(), **host}})
    else:
        _log(log_path, {"event": "start", "config_hash": chash, "method": method, "seed": int(seed),
                        "spec": spec.describe(), "config": cfg.to_dict(), "argv": list(sys.argv),
                        "placement": {**place.describe(), **host}})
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
                for group in opt.param_groups:
                    group["lr"] = lr_at(step, tcfg.epochs * steps_per_epoch, tcfg)
                total, terms, stats, z, chance = train_step(model, opt, bank, views, rows, data, spec, tcfg, lam,
                                                            step=step, epoch=epoch, extra=extra, third=third,
                                                            place=place, key_model=key_model)
                if chance is not None:
                    sums["physics_chance"] += chance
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
            val = _validate(model, clips, val_batches, data, bank, spec, cfg, seed, view_cfg, epoch, extra, place,
                            key_model)
            rec.update(val if val else {"val_loss": rec["loss"], "val_source": "train", "val_z_std": rec["z_std"]})
            rec["time_s"] = time.perf_counter() - t0
            rec["windows_per_s"] = n_win / max(rec["time_s"], 1e-9)
            st["history"].append(rec)
            st["epoch"] = epoch + 1
            # an objective may rule out its first epochs (HNM: only epochs that mix; Baseline.first_selectable_epoch)
            if epoch >= select_from and (rec["val_loss"] < st["best_val"] or tcfg.checkpoint == "last_epoch"):
                st["best_val"], st["best_epoch"] = float(rec["val_loss"]), epoch
                _save(_model_file(model, extra, epoch=epoch, val_loss=float(rec["val_loss"]), config_hash=chash,
                                  method=method, seed=int(seed), val_z_std=rec["val_z_std"], **head),
                      run_dir / "best.pt")
            keys = {} if key_model is None else {"key_model": key_model.state_dict()}
            _save({"model": model.state_dict(), "extra": {} if extra is None else extra.state_dict(),
                   "optimizer": opt.state_dict(), "bank": bank.state_dict(),
                   "torch_rng": torch.get_rng_state(), "config_hash": chash, **keys, **st}, ckpt_path)
            _log(log_path, rec)
            if stop_after_epoch is not None and st["epoch"] >= stop_after_epoch and st["epoch"] < tcfg.epochs:
                return {"status": "stopped", "epoch": st["epoch"], "run_dir": relpath(run_dir)}
    except NonFiniteLoss as err:
        _log(log_path, {"event": "non_finite", "message": str(err)})
        raise
    except Exception as err:
        new = place.failed(run_dir, err, f"epoch {st['epoch']} step {st['step']}", st["epoch"])
        if new is err:
            raise
        raise new from err
    finally:
        bar.close()

    last = st["history"][-1]
    _save(_model_file(model, extra, epoch=tcfg.epochs - 1, val_loss=float(last["val_loss"]), config_hash=chash,
                      method=method, seed=int(seed), **head), run_dir / "final.pt")
    result = {"status": "done", "method": method, "seed": int(seed), "config_hash": chash,
              "run_dir": relpath(run_dir), "epochs": tcfg.epochs, "best_epoch": st["best_epoch"],
              "best_val_loss": st["best_val"], "final_val_loss": float(last["val_loss"]), "history": st["history"],
              "best": "best.pt", "final": "final.pt",   # checkpoint files inside run_dir
              "collapse": collapse_report(st["history"], st["best_epoch"], tcfg.embed_dim)}
    if place.is_main:
        write_json(result_path, result)
    return result
