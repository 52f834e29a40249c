"""Data-stage profile: CPU-seconds per trajectory of every data stage and its sub-steps, on a small world.

    MUJOCO_GL=egl .venv/bin/python -m benchmarks.profile_data_stages                 # 3 falls + 2 ADLs per domain
    .venv/bin/python -m benchmarks.profile_data_stages --per-domain 4,2 --out artifacts/profile --digest d.txt
    .venv/bin/python -m benchmarks.profile_data_stages --cprofile 25                  # + the top functions

Runs the real stages in this process (``simfall.workers = physics.workers = 1``, so every sub-step is seen;
CPU time per trajectory does not depend on the worker count) on the profile's settings with
``simfall.counts`` cut to ``--per-domain FALLS,ADLS`` per domain, into a fresh artifacts folder (``--out``,
default a temporary one): SimFall generation -> benchmark index -> motion (estimator noise) -> contacts
(cleaning + retargeting, tracking rollout, window-boundary continuations) -> labels -> clips (decode,
person track, crop). Every sub-step is timed with ``time.process_time`` (CPU of all the process's
threads, so the software rasteriser's threads count) by wrapping the library function that does it;
"other" is the rest of the stage (file I/O, bookkeeping). Heavy imports are done before timing starts.

``--digest FILE`` writes ``tools/artifact_digest.py``'s digest of the stage outputs (stage keys included),
to check that a speed-up left every output byte-identical:
``diff before.txt after.txt && echo identical``. ``--json FILE`` writes every timed path's CPU-s per
trajectory (to take medians over repeated runs). The table and its before/after medians are in
``benchmarks/README.md`` ("Data-stage profile").
"""
from __future__ import annotations

import argparse
import contextlib
import cProfile
import functools
import inspect
import json
import os
import pstats
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
os.environ.setdefault("MUJOCO_GL", "egl")


class CpuTimer:
    """Inclusive process CPU time per call path (``stage/sub-step/...``), from wrapped functions."""

    def __init__(self):
        self.stack: list[str] = []
        self.total: dict[str, float] = {}
        self.calls: dict[str, int] = {}
        self._undo: list = []

    @contextlib.contextmanager
    def section(self, key: str):
        path = "/".join([*self.stack, key])
        self.stack.append(key)
        t = time.process_time()
        try:
            yield
        finally:
            self.total[path] = self.total.get(path, 0.0) + time.process_time() - t
            self.calls[path] = self.calls.get(path, 0) + 1
            self.stack.pop()

    def wrap(self, owner, attr: str, key: str) -> None:
        """Time every call of ``owner.attr`` as ``key`` below the current section (generators: each step)."""
        fn = inspect.getattr_static(owner, attr)
        if isinstance(fn, (staticmethod, classmethod)):
            raise TypeError(f"{attr}: wrap the function, not a {type(fn).__name__}")
        timer = self
        if inspect.isgeneratorfunction(fn):
            @functools.wraps(fn)
            def wrapped(*a, **kw):
                gen = fn(*a, **kw)
                while True:
                    with timer.section(key):
                        try:
                            item = next(gen)
                        except StopIteration:
                            return
                    yield item
        else:
            @functools.wraps(fn)
            def wrapped(*a, **kw):
                with timer.section(key):
                    return fn(*a, **kw)
        setattr(owner, attr, wrapped)
        self._undo.append((owner, attr, fn))

    def wrap_leaf(self, owner, attr: str, key: str) -> None:
        """A lighter :meth:`wrap` for a function called thousands of times per trajectory (``mj_step``):
        no section of its own, its CPU time added to ``<current section>/key``."""
        fn = getattr(owner, attr)
        clock, total, stack = time.process_time, self.total, self.stack

        def wrapped(*a, **kw):
            t = clock()
            r = fn(*a, **kw)
            path = "/".join(stack) + "/" + key
            total[path] = total.get(path, 0.0) + clock() - t
            return r

        setattr(owner, attr, wrapped)
        self._undo.append((owner, attr, fn))

    def replace(self, owner, attr: str, value) -> None:
        """Set ``owner.attr`` to ``value`` until :meth:`restore`."""
        self._undo.append((owner, attr, getattr(owner, attr)))
        setattr(owner, attr, value)

    def restore(self) -> None:
        for owner, attr, fn in reversed(self._undo):
            setattr(owner, attr, fn)
        self._undo.clear()


# (stage, [(sub-step key, label)]) in table order; keys are paths below the stage
STAGES = [
    ("simfall", "SimFall generation", [
        ("sample_task", "scenario + scene sampling"),
        ("simulate", "scenario simulation (controller + mj_step)"),
        ("simulate/mj_step", "  of which mj_step"),
        ("render", "rendering (model compile, mjr_render + readback)"),
        ("camera_noise", "camera noise"),
        ("encode", "video encoding (mp4v)"),
    ]),
    ("benchmark", "benchmark index + splits", []),
    ("motion", "motion (estimator-noise model)", [
        ("noise", "noisy_motion_from_gt"),
    ]),
    ("contacts", "contacts", [
        ("prepare_motion", "motion cleaning (gaps, bones)"),
        ("retarget", "retargeting"),
        ("retarget/fit_joints", "  of which IK (fit_joints)"),
        ("retarget/align_floor", "  of which floor alignment"),
        ("run_init", "models + reference (compile x2, smoothing, velocities)"),
        ("track", "tracking rollout"),
        ("track/mj_rollout", "  of which mujoco.rollout"),
        ("continuations", "continuations"),
        ("continuations/mj_rollout", "  of which mujoco.rollout"),
        ("write_json", "contacts JSON"),
    ]),
    ("labels", "labels", [
        ("read_contacts", "read contacts JSON"),
        ("window_labels", "window labels"),
        ("gt_labels", "ground-truth labels"),
    ]),
    ("clips", "clips", [
        ("decode", "decode (cv2 read + RGB)"),
        ("track_person", "person track"),
        ("crop", "crop + resize"),
    ]),
]


def instrument(timer: CpuTimer) -> None:
    import pharl_lib.data.clips as clips_mod
    import pharl_lib.data.person_box as pb
    import pharl_lib.motion as motion_mod
    import pharl_lib.paths as paths_mod
    import pharl_lib.physics.retarget as RT
    import pharl_lib.physics.rollout as R
    import pharl_lib.pipeline.stages as stages
    import pharl_lib.simfall.backend as backend
    import pharl_lib.simfall.camera_noise as cn
    import pharl_lib.simfall.generate as gen
    import pharl_lib.video as video

    # SimFall generation (make_trajectory looks these up at call time)
    timer.wrap(gen, "sample_task", "sample_task")
    timer.wrap(backend, "simulate", "simulate")
    import mujoco
    timer.wrap_leaf(mujoco, "mj_step", "mj_step")    # only the generator steps in Python
    timer.wrap(gen, "render_task", "render")          # model compile, FrameRenderer, mjr_render + readback
    timer.wrap(cn, "add_camera_noise", "camera_noise")
    timer.wrap(video, "write_video", "encode")
    # motion
    timer.wrap(stages, "noisy_motion_from_gt", "noise")
    # contacts
    timer.wrap(motion_mod, "prepare_motion", "prepare_motion")
    timer.wrap(RT, "retarget", "retarget")
    timer.wrap(RT, "fit_joints", "fit_joints")
    timer.wrap(RT, "align_floor", "align_floor")
    timer.wrap(R.SettingRun, "__init__", "run_init")
    timer.wrap(R.SettingRun, "track", "track")
    timer.wrap(R.SettingRun, "continuations", "continuations")

    class _Rollout:      # R.mj_rollout.rollout, timed where it is called
        rollout = R.mj_rollout.rollout

    timer.wrap(_Rollout, "rollout", "mj_rollout")
    timer.replace(R, "mj_rollout", _Rollout)
    timer.wrap(paths_mod, "write_json", "write_json")
    # labels
    timer.wrap(stages, "read_contacts", "read_contacts")
    timer.wrap(stages, "window_labels", "window_labels")
    timer.wrap(stages, "gt_labels", "gt_labels")
    # clips (fill_video_crops imports the person-box functions at call time)
    timer.wrap(clips_mod, "iter_frames", "decode")
    timer.wrap(pb, "track_person", "track_person")
    timer.wrap(pb, "window_crop_box", "crop")
    timer.wrap(pb, "crop_resize", "crop")


def run(args) -> dict:
    out = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="prof_data_"))
    os.environ["PHARL_ARTIFACTS"] = str(out)
    import cv2  # noqa: F401  (heavy imports before timing)
    import scipy.ndimage  # noqa: F401
    from mujoco import rollout  # noqa: F401

    import pharl_lib  # noqa: F401
    from pharl_lib import load_config, pipeline
    from pharl_lib.physics.render import gl_context

    falls, adls = (int(x) for x in args.per_domain.split(","))
    base = load_config(args.profile)
    counts = {d: [min(falls, c[0]), min(adls, c[1])] for d, c in base.simfall.counts.items()}
    cfg = load_config(args.profile, overrides={"simfall": {"counts": counts, "workers": 1},
                                               "physics": {"workers": 1}}, sets=args.set)
    gl_context()                                       # one per process, made once
    timer = CpuTimer()
    instrument(timer)
    prof = cProfile.Profile() if args.cprofile else None
    wall = time.perf_counter()
    cpu0 = time.process_time()
    try:
        if prof:
            prof.enable()
        with timer.section("simfall"):
            from pharl_lib.simfall.generate import load_simfall_index
            load_simfall_index(cfg, progress=False)
        with timer.section("benchmark"):
            index = pipeline.benchmark(cfg, progress=False)
        with timer.section("motion"):
            pipeline.motion(cfg, index)
        with timer.section("contacts"):
            win = pipeline.windows(cfg, index)
            pipeline.contacts(cfg, index, win, progress=False)
        with timer.section("labels"):
            pipeline.labels(cfg, index, progress=False)
        with timer.section("clips"):
            pipeline.clips(cfg, index, win)
        if prof:
            prof.disable()
    finally:
        timer.restore()
    cpu = time.process_time() - cpu0
    wall = time.perf_counter() - wall
    n = len(index)
    frames = int(index.n_frames.sum())
    video_s = float((index.n_frames / index.fps).sum())
    res = {"n": n, "frames": frames, "video_s": video_s, "windows": len(win), "cpu": cpu, "wall": wall,
           "timer": timer, "cfg": cfg, "out": out, "counts": counts}
    if prof:
        st = pstats.Stats(prof)
        st.sort_stats("tottime").print_stats(args.cprofile)
    if args.digest:
        tool = ROOT / "tools" / "artifact_digest.py"      # its lines: "<sha256>  <path>"
        with open(args.digest, "w") as f:
            subprocess.run([sys.executable, str(tool), str(out)], stdout=f, check=True)
    return res


def table(res: dict) -> str:
    n, t = res["n"], res["timer"].total
    lines = ["| stage / sub-step | CPU-s per trajectory | share of stage |", "|---|---:|---:|"]
    grand = 0.0
    for key, label, subs in STAGES:
        tot = t.get(key, 0.0)
        grand += tot
        lines.append(f"| **{label}** | **{tot / n:.3f}** | |")
        accounted = 0.0
        for sub, sl in subs:
            v = t.get(f"{key}/{sub}")
            if v is None:
                continue
            if "/" not in sub:
                accounted += v
            lines.append(f"| {sl} | {v / n:.3f} | {100 * v / max(tot, 1e-12):.0f} % |")
        if subs:
            lines.append(f"| other (I/O, bookkeeping) | {(tot - accounted) / n:.3f} | "
                         f"{100 * (tot - accounted) / max(tot, 1e-12):.0f} % |")
    lines.append(f"| **all data stages** | **{grand / n:.3f}** | |")
    return "\n".join(lines)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--profile", default="cpu")
    ap.add_argument("--per-domain", default="3,2", help="FALLS,ADLS per domain (default 3,2: 20 trajectories)")
    ap.add_argument("--set", action="append", default=[], metavar="SECTION.FIELD=VALUE")
    ap.add_argument("--out", default=None, help="artifacts folder (default: a fresh temporary one)")
    ap.add_argument("--digest", default=None, help="write the stage outputs' digest to this file")
    ap.add_argument("--cprofile", type=int, default=0, metavar="N", help="also print the top N functions")
    ap.add_argument("--json", default=None, help="also write the CPU-s per trajectory of every timed path here")
    args = ap.parse_args(argv)
    if args.out and Path(args.out).exists() and any(Path(args.out).iterdir()):
        sys.exit(f"--out {args.out} is not empty: the profile needs a fresh folder (nothing may be cached)")
    res = run(args)
    cfg = res["cfg"]
    print(f"profile {cfg.profile}, simfall.counts {res['counts']}: {res['n']} trajectories, {res['frames']} frames "
          f"({res['video_s']:.0f} s of video, {cfg.simfall.width} px wide), {res['windows']} windows; "
          f"one process (workers 1), {time.strftime('%Y-%m-%d')}")
    print(table(res))
    if args.json:
        per = {k: v / res["n"] for k, v in res["timer"].total.items()}
        Path(args.json).write_text(json.dumps({"n": res["n"], "cpu_per_traj": res["cpu"] / res["n"],
                                               "wall": res["wall"], "per_traj": per}, indent=1))
    print(f"total {res['cpu']:.1f} CPU-s ({res['cpu'] / res['n']:.2f} per trajectory), wall {res['wall']:.1f} s; "
          f"artifacts {res['out']}")


if __name__ == "__main__":
    main()
