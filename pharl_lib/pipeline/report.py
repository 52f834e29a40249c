"""The report world (docs/design.md §10): a sealed SimFall draw that the reported tables come from.

It is built by the same stages as the development world (:mod:`.evaluation_world`), with the same counts
(``eval_world.counts``) and labelling, and its own generator seed, the freeze file's ``report_seed``
(:mod:`.seal`). :func:`report_world` checks that the config is the frozen one, appends a row to the access
log and only then builds the world. Its windows carry split ``report``.

A run's metrics on it live beside its development-world evaluation, in ``<run>/report/<key>/`` (the key:
:func:`report_eval_key`), written by :func:`.runs.evaluate_run` as for the development world, so
re-scoring never retrains and never touches the development-world evaluation. Such a folder stores the
report world's embeddings under the development world's file name (``eval_world_embeddings_<ckpt>.npy``) and
its key under ``eval_world``, which is what :func:`pharl_lib.evaluation.compare.load_run_scores` reads.

    rw = report_world(cfg, "Table 2, 3 seeds", ["pharl", "vanilla"])       # checked, logged, built
    evaluate_on_report(cfg, "pharl", 0, rw)                               # metrics.json (cached)
    paired_table(cfg, "pharl", ["vanilla"], on=rw)                        # the paired bootstrap on it
"""
from __future__ import annotations

import pandas as pd

from .. import paths
from ..config import Config
from ..evaluation.compare import load_run_scores
from ..keys import frame_key, stage_key
from ..learning.methods import get_method
from ..provenance import provenance
from .evaluation_world import check_eval_world, eval_world_config, eval_world_settings
from .runs import EVAL_TARGETS, evaluate_run, run_dir, train
from .seal import (SMOKE_REPORT_SEED, SealRefused, access_log_path, append_access, check_seal, config_hash,
                   is_sealed)
from .stages import clips, given, labels, world

REPORT_SPLIT = "report"
# the rows without an encoder that may be scored on the report world besides the methods of learning/methods.py
REFERENCE_ROWS = ("box-geometry", "pose-reference")


class ReportWorld(tuple):
    """``(config, windows, clips)`` of the report world, as :func:`report_world` returns it after the seal
    check and the access row; it unpacks like :func:`.evaluation_world.eval_world`'s triple. Also
    ``seed``, ``methods`` and ``purpose`` (as logged), ``config_hash`` (of the config it was opened under)
    and ``split`` (``"report"``)."""

    split = REPORT_SPLIT

    def __new__(cls, wcfg: Config, lab: pd.DataFrame, arr, *, seed: int, methods, purpose: str, cfg_hash: str):
        self = super().__new__(cls, (wcfg, lab, arr))
        self.seed, self.methods, self.purpose, self.config_hash = int(seed), tuple(methods), purpose, cfg_hash
        return self

    def require(self, cfg: Config, name: str) -> None:
        """Refuse to score ``name`` under ``cfg`` unless the access row named it and ``cfg`` is the config
        the world was opened under."""
        if config_hash(cfg) != self.config_hash:
            raise SealRefused(f"this report world was opened under config {self.config_hash}, not "
                              f"{config_hash(cfg)}: open it again with report_world(cfg, ...)")
        if name not in self.methods:
            raise SealRefused(f"'{name}' is not among the methods its access row names ({', '.join(self.methods)}): "
                              f"open it with report_world(cfg, purpose, methods=[..., '{name}'])")

    def run_scores(self, cfg: Config, method: str, seeds, split: str, target: str, ckpt: str = "best", *,
                   index=None, lab=None) -> list:
        """The per-window scores of ``method``'s runs on the report world (for :func:`.runs.paired_table`)."""
        return report_run_scores(cfg, method, seeds, self, target, ckpt, index=index, lab=lab)


def report_world_config(cfg: Config, seed: int) -> Config:
    """The report world's config: the development world's (:func:`.evaluation_world.eval_world_config`),
    with SimFall's generator seed ``seed``."""
    others = {"simfall.seed": cfg.simfall.seed, "eval_world.seed": cfg.eval_world.seed}
    clash = [k for k, v in others.items() if int(v) == int(seed)]
    if clash:
        raise SealRefused(f"the report world's seed {seed} is also {clash[0]}: it must be a world of its own")
    w = eval_world_config(cfg)
    w.simfall.seed = int(seed)
    return w


def report_world_key(cfg: Config, seed: int) -> str:
    """Identifies a report world: its seed, its counts and every setting it shares with the runs."""
    return stage_key("report_world", {"seed": int(seed), "counts": cfg.eval_world.counts}, eval_world_settings(cfg))


def report_world(cfg: Config, purpose: str, methods, progress: bool = True) -> ReportWorld:
    """The report world of ``cfg`` for scoring ``methods`` (method names, or :data:`REFERENCE_ROWS`).

    First the seal: the freeze file must have frozen ``cfg`` (:func:`.seal.check_seal`, else
    :class:`~.seal.SealRefused`); then a row (date, commit, config hash, methods, ``purpose``) goes into the
    access log; then the world is built by the stages (cached) and returned with split ``report``. The
    ``smoke`` profile is not sealed: it draws :data:`~.seal.SMOKE_REPORT_SEED` and logs under the artifacts
    root.
    """
    methods = [m.strip() for m in ([methods] if isinstance(methods, str) else methods) if m and m.strip()]
    if not methods:
        raise SealRefused("report_world: name the methods to be scored (they go into the access log)")
    for m in methods:
        if m not in REFERENCE_ROWS:
            try:
                get_method(m)
            except KeyError as exc:
                raise SealRefused(f"report_world: {exc.args[0]}") from None
    seed = check_seal(cfg).report_seed if is_sealed(cfg) else SMOKE_REPORT_SEED
    wcfg = report_world_config(cfg, seed)
    check_eval_world(cfg, wcfg, "the report world")
    h = config_hash(cfg)
    append_access(access_log_path(cfg), cfg.profile, h, seed, methods, purpose)
    index, lab = world(wcfg, progress)
    arr = clips(wcfg, index, lab)
    return ReportWorld(wcfg, lab.assign(split=REPORT_SPLIT), arr, seed=seed, methods=methods,
                       purpose=purpose.strip(), cfg_hash=h)


def report_worlds(configs: dict[str, Config], purpose: str, progress: bool = True) -> dict[str, ReportWorld]:
    """``{method: report world}`` for methods that each train under their own config (``{method: config}``,
    e.g. at their chosen cells, :mod:`.schedules`): the world is opened once per distinct config (one seal
    check and one access row each, naming the methods scored under it); the world itself is built once."""
    groups: dict[str, list[str]] = {}
    for m, c in configs.items():
        groups.setdefault(config_hash(c), []).append(m)
    out = {}
    for ms in groups.values():
        rw = report_world(configs[ms[0]], purpose, ms, progress)
        out.update({m: rw for m in ms})
    return out


def report_eval_key(cfg: Config, lab: pd.DataFrame, rw: ReportWorld) -> str:
    """What a run's report-world metrics depend on besides its weights: the evaluation settings, the
    targets, the report world and the labelled windows of both worlds."""
    cols = lambda df: df[["window_id", "split"] + [c for c in EVAL_TARGETS if c in df]]   # noqa: E731
    return stage_key("report", cfg.section_hash("evaluation"), EVAL_TARGETS, (REPORT_SPLIT,),
                     report_world_key(cfg, rw.seed), frame_key(cols(lab)), frame_key(cols(rw[1])))


def report_dir(cfg: Config, method: str, seed: int, rw: ReportWorld, lab: pd.DataFrame | None = None):
    """``<run>/report/<key>``: where a run's report-world evaluation lives (``lab``: the training world's
    labels, read when not given)."""
    lab = given(lab, labels, cfg, progress=False)
    return run_dir(cfg, method, seed) / "report" / report_eval_key(cfg, lab, rw)


def evaluate_on_report(cfg: Config, method: str, seed: int, rw: ReportWorld, progress: bool = False, *,
                       index: pd.DataFrame | None = None, lab: pd.DataFrame | None = None) -> dict:
    """Score one run on the report world (cached in :func:`report_dir`), training it first (with its
    development-world evaluation) if it does not exist. ``method`` must be among the access row's methods.
    Returns the ``metrics.json``: per checkpoint, per target, the ``report`` split."""
    rw.require(cfg, method)
    spec = get_method(method)
    if lab is None:
        index, lab = world(cfg, progress=False)
    edir = report_dir(cfg, method, seed, rw, lab)
    dst = edir / "metrics.json"
    if dst.exists():
        return paths.read_json(dst)
    train(cfg, method, seed, progress=progress, index=index, lab=lab)       # cached: never retrains
    wcfg, rlab, rclips = rw
    metrics = {"method": method, "seed": seed, "label_mode": spec.label_column(cfg.train),
               "reference": spec.reference, "world": REPORT_SPLIT, "provenance": provenance(cfg),
               "report_world": {"seed": rw.seed, "key": report_world_key(cfg, rw.seed), "purpose": rw.purpose}}
    metrics.update(evaluate_run(cfg, run_dir(cfg, method, seed), lab, clips(cfg, index, lab), rlab, rclips, seed,
                                out_dir=edir, splits=(REPORT_SPLIT,)))
    metrics["eval_world"] = report_world_key(cfg, rw.seed)   # the world key load_run_scores reads
    metrics["eval_key"] = edir.name
    paths.write_json(dst, metrics)
    return metrics


def report_run_scores(cfg: Config, method: str, seeds, rw: ReportWorld, target: str = "union", ckpt: str = "best",
                      *, index: pd.DataFrame | None = None, lab: pd.DataFrame | None = None) -> list:
    """The stored report-world scores of ``method``'s runs (one per seed; default the profile's), for
    :func:`pharl_lib.evaluation.compare.paired_difference`. Scores what is missing."""
    seeds = list(cfg.train.seeds) if seeds is None else list(seeds)
    if lab is None:
        index, lab = world(cfg, progress=False)
    for s in seeds:
        evaluate_on_report(cfg, method, s, rw, index=index, lab=lab)
    return [load_run_scores(report_dir(cfg, method, s, rw, lab), REPORT_SPLIT, target, ckpt) for s in seeds]
