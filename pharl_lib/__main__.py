"""Command line: ``python -m pharl_lib STAGE --profile P`` (docs/design.md §4).

Stages: benchmark, windows, pose, motion, contacts, labels, clips, data, train. A stage builds the stages it
needs; ``data`` builds every one a run reads (the training benchmark's labels and clips, and the development
world), so that parallel ``train --part`` processes find them built.
``python -m pharl_lib embed VIDEO... --run RUN_DIR [--out DIR]`` runs a trained encoder on video files
(:mod:`pharl_lib.embed`). ``python -m pharl_lib freeze --profile cpu --reason "..."`` declares the config
the report world may be scored under, and ``freeze --check`` says whether a profile is frozen
(:mod:`pharl_lib.pipeline.seal`, freeze/README.md). The project's own errors
(:class:`pharl_lib.errors.PharlError`) end a command with one line, ``error: <message>``, and exit code 2;
any other exception is a bug and keeps its traceback.
Any config field can be overridden with ``--set section.field=value`` (repeatable), e.g.
``python -m pharl_lib train --profile smoke --set train.epochs=3 --set simfall.seed=5``.
``train`` also runs under ``torchrun --nproc-per-node N -m pharl_lib train ...`` (one process per GPU;
pharl_lib/learning/distributed.py); ``--executor dask://HOST:PORT`` spreads generation and labelling
over a Dask cluster (pharl_lib/executors.py).
"""
from __future__ import annotations

import argparse
import json
import sys

import torch.distributed

from . import pipeline
from .config import load_config
from .embed import RUN_LAYOUT, embed_videos
from .errors import PharlError
from .executors import check_executor
from .learning.device import resolve_device
from .learning.distributed import init_from_env, rank_device_spec
from .learning.methods import get_method
from .pipeline import schedules, seal
from .pose.stage import pose

STAGES = ("benchmark", "windows", "pose", "motion", "contacts", "labels", "clips", "data", "train")


def embed_main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(prog="python -m pharl_lib embed",
                                 description="window embeddings and severity scores of video files")
    ap.add_argument("videos", nargs="+", help="video files")
    ap.add_argument("--run", required=True, help=f"a training run folder: {RUN_LAYOUT}")
    ap.add_argument("--eval", dest="eval_key", default=None, metavar="KEY",
                    help="use the evaluation RUN/eval/KEY (default: the one under the run's recorded settings)")
    ap.add_argument("--target", default="union", help="whose severity axis: union (default) | gt_union")
    ap.add_argument("--device", default="auto", help="cpu | cuda | cuda:N | auto (default: auto)")
    ap.add_argument("--out", default=None, help="output folder (default RUN/eval/KEY/embed)")
    ap.add_argument("--no-plot", action="store_true", help="write the CSVs only")
    ap.add_argument("--axis-from", default=None, metavar="DATASET",
                    help="fit the severity axis on the physics labels of DATASET's videos (its root in "
                         "PHARL_DATA_<DATASET>), not the run's own")
    args = ap.parse_args(argv)
    rep = embed_videos(args.videos, args.run, args.out, plot=not args.no_plot, eval_key=args.eval_key,
                       target=args.target, device=args.device, axis_dataset=args.axis_from)
    a = rep.attrs
    print(f"run {a['run_dir']} (trained on {a['trained_on']}), evaluation {a['eval_key']} (target {a['target']}, "
          f"best.pt), axis: {a['axis']} -> {a['out_dir']}")
    if a["warning"]:
        print(f"warning: {a['warning']}", file=sys.stderr)
    print(rep.drop(columns="reason").to_string(index=False))
    for r in rep.itertuples():
        if r.status != "ok":
            print(f"error: {r.reason}", file=sys.stderr)
    return 0 if (rep.status == "ok").all() else 1


def freeze_main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(prog="python -m pharl_lib freeze",
                                 description="declare the config the report world may be scored under "
                                             "(freeze/report_world.toml), or --check a profile against it")
    ap.add_argument("--profile", default=None, help="cpu | paper (PHARL_PROFILE overrides)")
    ap.add_argument("--reason", default=None, help="why this declaration: one line (required unless --check)")
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="SECTION.FIELD=VALUE",
                    help="freeze the profile with this field overridden (repeatable)")
    ap.add_argument("--variant", action="append", default=[], metavar="'A=1;B=2'",
                    help="also freeze the profile with these --set items (';'-separated; repeatable), e.g. one "
                         "method's tuned cell")
    ap.add_argument("--at-best", action="store_true",
                    help="also freeze each method's chosen cell of the tuning grid (figures/04_tuning_chosen.csv) "
                         "as a variant")
    ap.add_argument("--check", action="store_true", help="print the declaration in force and whether the "
                                                          "profile (with --set) is frozen by it; exit 1 if not")
    args = ap.parse_args(argv)
    cfg = load_config(args.profile, sets=args.sets)
    if args.check:
        d = seal.current_declaration()
        h = seal.config_hash(cfg)
        print(f"declaration {d.number} ({d.date}, profile {d.profile}, report seed {d.report_seed}): "
              f"{d.reason}\nfrozen: {', '.join(d.frozen_hashes())}\n{cfg.profile}: {h} "
              f"({'frozen' if h in d.frozen_hashes() else 'NOT frozen'})")
        return 0 if h in d.frozen_hashes() else 1
    if not args.reason:
        print("error: a declaration needs --reason \"...\" (one line)", file=sys.stderr)
        return 2
    variants = [[x.strip() for x in v.split(";") if x.strip()] for v in args.variant]
    if args.at_best:
        try:
            chosen = schedules.chosen_overrides(profile=cfg.profile)
        except ValueError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        variants += [schedules.variant_sets(ov) for ov in chosen.values()]
    d = seal.declare(cfg.profile, args.reason, sets=args.sets, variants=variants)
    print(f"declaration {d.number}: profile {d.profile}, config hash {d.config_hash}"
          f"{''.join(f', variant {h}' for _, h in d.variants)}, report seed {d.report_seed}, {d.date}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Run one command; a project error (:class:`~pharl_lib.errors.PharlError`) ends it with ``error: <message>`` on one
    line of stderr and exit code 2."""
    try:
        return _main(argv)
    except PharlError as exc:
        print("error: " + " ".join(line.strip() for line in str(exc).splitlines()), file=sys.stderr)
        return 2


def _main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv and argv[0] == "embed":
        return embed_main(argv[1:])
    if argv and argv[0] == "freeze":
        return freeze_main(argv[1:])
    ap = argparse.ArgumentParser(prog="python -m pharl_lib", description=__doc__.splitlines()[0])
    ap.add_argument("stage", choices=STAGES)
    ap.add_argument("--profile", default=None, help="smoke | cpu | paper (PHARL_PROFILE overrides)")
    ap.add_argument("--datasets", default=None, help="comma-separated: simfall,le2i,urfd,caucafall,gmdcsa24")
    ap.add_argument("--method", default="pharl",
                    help="train: method name(s), comma-separated (pharl, pharl-binary, vanilla, hnm, bt, simsiam, "
                         "cd, mgc, random, supervised, pharl-gt, ...)")
    ap.add_argument("--seed", default="0", help="train: seed(s), comma-separated")
    ap.add_argument("--part", default="0/1", metavar="K/N",
                    help="train: run only every N-th (method, seed) job from the K-th, so N processes share a batch")
    ap.add_argument("--threads", type=int, default=None,
                    help="train: torch threads per process (train.num_threads; keys nothing)")
    ap.add_argument("--schedule", default="shared", metavar="shared|best|shared,best",
                    help="train: the profile's schedule for every method (shared, default), each method at its "
                         "chosen cell of the tuning grid (best: figures/04_tuning_chosen.csv; methods without "
                         "one are skipped), or both")
    ap.add_argument("--label-mode", default=None, help="train: union | window | continuation | trajectory")
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="SECTION.FIELD=VALUE",
                    help="override one config field (repeatable), e.g. --set train.epochs=3")
    ap.add_argument("--device", default=None, help="train: cpu | cuda | cuda:N | auto (default: auto)")
    ap.add_argument("--executor", default=None,
                    help="SimFall generation and contacts: local (processes) | dask://HOST:PORT (a Dask scheduler)")
    args = ap.parse_args(argv)
    overrides: dict = {}
    if args.datasets:
        overrides["data"] = {"datasets": [d.strip() for d in args.datasets.split(",") if d.strip()]}
    if args.label_mode:
        overrides.setdefault("train", {})["label_mode"] = args.label_mode
    if args.device:
        overrides.setdefault("train", {})["device"] = args.device
    if args.threads:
        overrides.setdefault("train", {})["num_threads"] = args.threads
    try:
        args.jobs = train_jobs(args.method, args.seed, args.part, args.schedule)
        args.single = len(train_jobs(args.method, args.seed, schedule=args.schedule)) == 1   # its full metrics
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.executor:
        overrides["simfall"] = {"executor": args.executor}
        overrides["physics"] = {"executor": args.executor}
    cfg = load_config(args.profile, overrides, sets=args.sets)
    check_executor(cfg.physics.executor)
    if cfg.simfall.executor != cfg.physics.executor:
        check_executor(cfg.simfall.executor)
    if args.stage == "train":
        resolve_device(cfg.train.device)   # --device cuda without a GPU: say so before anything runs
    if args.stage == "train":   # a bad method name fails before any data stage runs
        try:
            for method, _, _ in args.jobs:
                get_method(method)
        except KeyError as exc:
            print(f"error: {exc.args[0]}", file=sys.stderr)
            return 2
        try:
            args.jobs = job_configs(cfg, args.jobs)
        except ValueError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
    return _run(args, cfg)


def train_jobs(methods: str, seeds: str, part: str = "0/1", schedule: str = "shared") -> list[tuple[str, int, str]]:
    """The (method, seed, schedule) jobs of ``--method a,b --seed 0,1,2 --part K/N --schedule shared,best``:
    schedule-major (every shared job first), then seed-major (all methods of the first seed first); part K
    of N keeps every N-th job from the K-th."""
    ms = [m.strip() for m in str(methods).split(",") if m.strip()]
    scheds = [x.strip() for x in str(schedule).split(",") if x.strip()]
    try:
        ss = [int(x) for x in str(seeds).split(",") if x.strip()]
        k, n = (int(x) for x in str(part).split("/"))
    except ValueError:
        raise ValueError(f"--seed {seeds!r} / --part {part!r}: expected integers like 0,1,2 and K/N like 0/2")
    bad = [x for x in scheds if x not in schedules.SCHEDULES]
    if bad or not scheds:
        raise ValueError(f"--schedule {schedule!r}: expected shared, best or shared,best")
    if not ms or not ss or not 0 <= k < n:
        raise ValueError(f"nothing to train: --method {methods!r} --seed {seeds!r} --part {part!r}")
    jobs = [(m, s, x) for x in scheds for s in ss for m in ms]
    return jobs[k::n]


def job_configs(cfg, jobs) -> list[tuple[str, int, object]]:
    """``(method, seed, config)`` per job (:func:`pharl_lib.pipeline.schedules.schedule_config`): ``cfg`` for a
    shared job; a ``best`` job is dropped when the method has no chosen cell for this profile, or when its
    cell is the shared schedule (the shared job trains that run)."""
    chosen = None
    out = []
    for method, seed, sched in jobs:
        if sched == "best" and chosen is None:
            chosen = schedules.chosen_overrides(profile=cfg.profile)
        c = schedules.schedule_config(cfg, method, sched, chosen)
        if c is not None:
            out.append((method, seed, c))
    return out


def _summary_line(method: str, seed: int, m: dict, at_best: bool = False) -> str:
    w = m["best"]["union"].get("world", {}).get("metrics", {})
    t = m["best"]["union"].get("test", {}).get("metrics", {})
    sec = m.get("seconds", {})
    what = f"{method:>12s} seed {seed}" + (" (at its best)" if at_best else "")
    return (f"{what}: world rho {w.get('spearman_rho', float('nan')):+.3f} "
            f"POA {w.get('poa_macro', float('nan')):.3f} | test rho {t.get('spearman_rho', float('nan')):+.3f} "
            f"POA {t.get('poa_macro', float('nan')):.3f} | train {sec.get('train', 0):.0f} s, "
            f"evaluate {sec.get('evaluate', 0):.0f} s")


def _run(args, cfg) -> int:
    if args.stage == "benchmark":
        idx = pipeline.benchmark(cfg)
        print(idx.groupby(["dataset", "split"]).size().unstack(fill_value=0).to_string())
    elif args.stage == "windows":
        w = pipeline.windows(cfg)
        print(w.groupby(["dataset", "split"]).size().unstack(fill_value=0).to_string())
    elif args.stage == "pose":
        out = pose(cfg, pipeline.benchmark(cfg))
        print(out)
        print((out / "pose.csv").read_text())
    elif args.stage == "motion":
        print(pipeline.motion(cfg))
    elif args.stage == "contacts":
        print(pipeline.contacts(cfg))
    elif args.stage == "labels":
        lab = pipeline.labels(cfg)
        print(lab.groupby("split")[cfg.train.label_mode].value_counts().unstack(fill_value=0).to_string())
    elif args.stage == "clips":
        arr = pipeline.clips(cfg)
        print(f"clips {arr.shape} {arr.dtype}")
    elif args.stage == "data":   # every data stage a run reads, built once before parallel training
        index, lab = pipeline.world(cfg)
        arr = pipeline.clips(cfg, index, lab)
        _, wlab, warr = pipeline.eval_world(cfg)
        print(f"training benchmark: {len(index)} trajectories, clips {arr.shape}; "
              f"development world: {wlab.traj_id.nunique()} trajectories, clips {warr.shape}")
    elif args.stage == "train":
        if args.threads:   # embedding and probes of cached runs too, not only training
            torch.set_num_threads(args.threads)
        ctx = init_from_env(cfg.train.device)   # torchrun: join the process group (None otherwise)
        try:
            if ctx is not None:
                resolve_device(rank_device_spec(cfg.train.device, ctx))
                if ctx.is_main:   # rank 0 builds labels and clips once; the others then read them
                    pipeline.clips(cfg, *pipeline.world(cfg))
                ctx.barrier()
            for method, seed, jcfg in args.jobs:
                m = pipeline.train(jcfg, method, seed, progress=ctx is None or ctx.is_main)
                if ctx is not None and not ctx.is_main:
                    continue
                if args.single:
                    rows = {f"{t}/{sp}": m["best"][t][sp].get("metrics", m["best"][t][sp].get("error"))
                            for t in m["targets"] for sp in pipeline.EVAL_SPLITS}
                    print(json.dumps(rows, indent=1, default=str))
                else:
                    print(_summary_line(method, seed, m, jcfg is not cfg), flush=True)
        finally:
            if ctx is not None:
                torch.distributed.destroy_process_group()
    return 0


if __name__ == "__main__":
    sys.exit(main())
