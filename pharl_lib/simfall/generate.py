"""SimFall generator: simulate, render and write every trajectory; build the trajectory index (paper §4.1).

Output under ``paths.stage_dir("simfall", cfg.section_hash("simfall"))``::

    videos/<traj_id>.mp4      RGB video at the domain's fps (pharl_lib.video.write_video)
    joints/<traj_id>.npz      joints float32 (T, 17, 3), conf float32 (T, 17) = 1, fps, source = "simfall-gt"
    contacts/<traj_id>.json   {"records": [docs/design.md §7 records],
                               "meta": {scenario, seed, sim info, scene, timing, ...}}
    index.csv                 docs/design.md §5 columns + head_contact (one row per written trajectory,
                              sorted by traj_id)
    report.csv                traj_id, attempt, reason, action: every unstable / failed attempt
    failures.csv              the same columns, one row per trajectory that could not be generated (its
                              last attempt); only when some failed
    timing.csv                per trajectory seconds spent in simulation, rendering (+ noise) and encoding

Which trajectories a world holds, and their ids, subjects, rooms and seeding, are set by :mod:`.tasks`. The index's
``meta`` JSON holds the domain, scenario kind / activity / direction / initiation / response, lighting,
room, camera, noise level, ``in_view`` (share of frames with pelvis, head and ankles inside the image) and
the attempt used.

An unstable simulation (``SimulationUnstable``) is retried with ``attempt + 1`` up to ``cfg.simfall.max_retries``
times. Any other error inside one trajectory's work (sampling, simulation, rendering, writing, or the
task itself) fails that trajectory only: it is listed in ``failures.csv``, its partial files are
removed, the index holds the others, and one warning names them. When no trajectory at all could be
generated the generator stops with :class:`~pharl_lib.guards.EmptyStageInput` naming the world (its
folder and ``simfall.seed``), the first failure (traj id and reason) and ``report.csv``, and writes no
``index.csv`` (so the next call tries again).
Every file is written atomically and the contacts JSON last, so a trajectory whose three files exist is
complete and a re-run skips it (resume). Work is spread over ``cfg.simfall.workers`` spawned processes,
or the workers of a Dask cluster with ``cfg.simfall.executor = "dask://HOST:PORT"`` (pharl_lib/executors.py),
each building its own models and renderers (EGL contexts are not shared across processes).
"""
from __future__ import annotations

import dataclasses
from functools import partial
import json
import time
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
from tqdm.auto import tqdm

import pharl_lib  # noqa: F401  (MUJOCO_GL before mujoco)
from pharl_lib import paths, seeding
from pharl_lib.executors import run_jobs
from pharl_lib.guards import EmptyStageInput, check_main_guard, require, shown
from pharl_lib.simfall.looks import look_of
from pharl_lib.simfall.tasks import DEFAULT_BACKEND, plan_tasks, resolve_backend, sample_task

DATASET = "simfall"
INDEX_COLUMNS = ["traj_id", "dataset", "subject", "video", "fps", "n_frames", "width", "height", "fall",
                 "fall_start", "fall_end", "split", "meta", "head_contact"]
REPORT_COLUMNS = ["traj_id", "attempt", "reason", "action"]
TIMING_COLUMNS = ["traj_id", "domain", "n_frames", "attempts", "sim_s", "render_s", "noise_s", "encode_s",
                  "write_s", "total_s"]
_SCENARIO_KEYS = ("kind", "activity", "direction", "initiation", "response")


def simfall_root(cfg) -> Path:
    """The SimFall artifact folder for ``cfg`` (the data root its index's ``video`` paths are relative to)."""
    return paths.stage_dir(DATASET, cfg.section_hash("simfall"))


def _files(root: Path, tid: str) -> dict[str, Path]:
    return {"video": root / "videos" / f"{tid}.mp4", "joints": root / "joints" / f"{tid}.npz",
            "contacts": root / "contacts" / f"{tid}.json"}


def _to_dict(obj) -> dict:
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return dataclasses.asdict(obj)
    if isinstance(obj, dict):
        return dict(obj)
    return dict(vars(obj))


def _jsonable(x):
    """Round-trip through JSON (numpy scalars/arrays become plain numbers/lists)."""
    return json.loads(json.dumps(x, default=paths._json_default))


def _is_unstable(exc: BaseException, backend) -> bool:
    cls = getattr(backend, "SimulationUnstable", None)
    return (cls is not None and isinstance(exc, cls)) or type(exc).__name__ == "SimulationUnstable"


def _load_model(backend, xml: str):
    loader = getattr(backend, "load_model", None)
    if loader is None:
        try:
            from pharl_lib.physics.humanoid import load_model as loader  # noqa: PLC0415
        except ImportError:
            loader = None
    if loader is None:
        import mujoco  # noqa: PLC0415
        return mujoco.MjModel.from_xml_string(xml)
    return loader(xml)


def _cached(root: Path, tid: str) -> dict | None:
    f = _files(root, tid)
    if not all(p.exists() for p in f.values()):
        return None
    try:
        meta = paths.read_json(f["contacts"])["meta"]
        return {"status": "cached", "row": meta["index_row"], "timing": meta["timing"],
                "report": meta.get("attempts", [])}
    except (OSError, KeyError, ValueError):
        return None                                    # unreadable: regenerate


def simulate_task(task: dict, seed: int, width: int, duration_s: float, sim_dt: float, max_retries: int,
                  backend=DEFAULT_BACKEND, look: dict | None = None):
    """Sample and simulate one task, retrying an unstable simulation with ``attempt + 1``.

    Returns ``(scene, scenario, result, attempt, report, sim_s)``: ``result`` is None when every attempt
    failed; ``report`` lists the failed attempts; ``sim_s`` is the successful simulation's seconds.
    """
    backend = resolve_backend(backend)
    report: list[dict] = []
    for attempt in range(max_retries + 1):
        try:
            scene, scenario = sample_task(task, seed, width, duration_s, attempt, backend, look=look)
            t0 = time.perf_counter()
            result = backend.simulate(scenario, scene, sim_dt=sim_dt)
        except Exception as exc:  # noqa: BLE001  (recorded, never stops the batch)
            unstable = _is_unstable(exc, backend)
            last = attempt == max_retries or not unstable
            report.append({"traj_id": task["traj_id"], "attempt": attempt, "reason": f"{type(exc).__name__}: {exc}",
                           "action": ("retry" if not last else "dropped") if unstable else "failed"})
            if last:
                return None, None, None, attempt, report, 0.0
            continue
        return scene, scenario, result, attempt, report, time.perf_counter() - t0


def render_task(result, scene, backend=DEFAULT_BACKEND):
    """``(frames uint8 (T, H, W, 3), model, data)``: a simulated task rendered from the scene's camera,
    without camera noise (``data`` holds the camera pose for projections)."""
    import mujoco  # noqa: PLC0415

    from pharl_lib.physics.render import FrameRenderer

    textures = getattr(scene, "textures", None)
    if textures:                       # simfall.textures: the room's procedural pixels go in at compile
        from pharl_lib.simfall.looks import textured_model

        model = textured_model(result.model_xml, textures)
    else:
        model = _load_model(resolve_backend(backend), result.model_xml)
    data = mujoco.MjData(model)
    renderer = FrameRenderer(model, scene.width, scene.height, camera="cam", headlight=scene.meta.get("headlight"))
    try:
        frames = renderer.render_trajectory(data, np.asarray(result.qpos, dtype=np.float64))
    finally:
        renderer.close()
    return frames, model, data


def make_trajectory(task: dict, ctx: dict) -> dict:
    """Simulate, render and write one trajectory (retrying unstable simulations); returns row, timing, report.

    ``ctx``: root, seed, width, sim_dt, duration_s, max_retries, backend (module name or object).
    """
    from pharl_lib.physics.render import in_view_fraction
    from pharl_lib.simfall.camera_noise import add_camera_noise  # noqa: PLC0415
    from pharl_lib.video import write_video  # noqa: PLC0415

    root = Path(ctx["root"])
    tid, domain, index, fall = task["traj_id"], task["domain"], task["index"], task["fall"]
    cached = _cached(root, tid)
    if cached is not None:
        return cached
    backend = resolve_backend(ctx["backend"])
    seed = int(ctx["seed"])
    t_start = time.perf_counter()
    look = dict(ctx.get("look") or {})
    scene, scenario, result, attempt, report, sim_s = simulate_task(
        task, seed, ctx["width"], ctx["duration_s"], ctx["sim_dt"], int(ctx["max_retries"]), backend, look=look)
    if result is None:
        return {"status": "failed", "row": None, "timing": None, "report": report}

    try:
        # ---- render
        t0 = time.perf_counter()
        frames, model, data = render_task(result, scene, backend)
        render_s = time.perf_counter() - t0
        joints = np.asarray(result.joints, dtype=np.float32)
        # share of frames with pelvis, head and both ankles inside the image (data holds the camera pose)
        in_view = in_view_fraction(model, data, joints[:, [0, 10, 3, 6]], scene.width, scene.height) if len(joints) else 0.0
        t0 = time.perf_counter()
        frames = add_camera_noise(frames, seeding.rng(seed, domain, index, attempt, "noise"), scene.camera_noise,
                                  night=scene.lighting == "night")
        degraded = None
        if look.get("degrade") == "video":       # a camera's processing after its sensor noise
            from pharl_lib.simfall.looks import degrade_video, look_rng

            frames, degraded = degrade_video(frames, look_rng(seed, "degrade", domain, index, attempt))
        noise_s = time.perf_counter() - t0
        # ---- encode
        f = _files(root, tid)
        t0 = time.perf_counter()
        write_video(f["video"], frames, scene.fps)
        encode_s = time.perf_counter() - t0
        # ---- ground truth
        t0 = time.perf_counter()
        n = len(frames)
        if joints.shape[0] != n:
            raise ValueError(f"{tid}: joints have {joints.shape[0]} rows for {n} frames")
        paths.write_npz(f["joints"], joints=joints, conf=np.ones(joints.shape[:2], dtype=np.float32),
                        fps=np.float64(scene.fps), source=np.array("simfall-gt"))
        records = _jsonable(list(result.contacts))
        scen = _jsonable(_to_dict(scenario))
        if scen.get("girth") == 1.0:             # the default build: the scenario as before simfall.people
            scen.pop("girth")
        interval = result.fall_interval
        fall_start, fall_end = (None, None) if interval is None else (int(interval[0]), int(interval[1]))
        cam = scene.meta["camera"]
        row_meta = {"domain": domain, **{k: scen[k] for k in _SCENARIO_KEYS if k in scen},
                    "lighting": scene.lighting, "room": scene.meta["room"],
                    "camera": {"mode": cam["mode"], "pos": cam["pos"], "target": cam["target"], "fovy": cam["fovy"]},
                    "camera_noise": round(scene.camera_noise, 4), "in_view": round(in_view, 3), "attempt": attempt}
        if "camera" in look:                     # the one lever that moves the world, not only its look: it keys
            row_meta["look"] = {"camera": look["camera"]}     # the index, and so the motion and labels
        # the others (people, textures, lighting, degrade) leave the simulation bit for bit as it is (render-only,
        # massless, non-colliding geoms; tests/test_simfall_looks.py), so a world drawn with them shares its labels
        row = {"traj_id": tid, "dataset": DATASET, "subject": task["subject"], "video": f"videos/{tid}.mp4",
               "fps": float(scene.fps), "n_frames": int(n), "width": int(scene.width), "height": int(scene.height),
               "fall": bool(fall), "fall_start": fall_start, "fall_end": fall_end, "split": "",
               "meta": json.dumps(row_meta, sort_keys=True),
               "head_contact": any(rec.get("group") == "head" for rec in records)}
        write_s = time.perf_counter() - t0
        timing = {"traj_id": tid, "domain": domain, "n_frames": int(n), "attempts": attempt + 1,
                  "sim_s": round(sim_s, 4), "render_s": round(render_s, 4), "noise_s": round(noise_s, 4),
                  "encode_s": round(encode_s, 4), "write_s": round(write_s, 4),
                  "total_s": round(time.perf_counter() - t_start, 4)}
        meta = {"traj_id": tid, "scenario": scen, **({"look": {**look, **({"degrade": degraded} if degraded else {})}}
                                                      if look else {}),
                "seed": {"seed": seed, "keys": [domain, index, attempt],
                         "derived": seeding.derive_seed(seed, domain, index, attempt)},
                "sim": {"n_steps": int(result.n_steps), "sim_seconds": float(result.sim_seconds),
                        "sim_dt": float(ctx["sim_dt"]), "warnings": _jsonable(list(result.warnings or [])),
                        **_jsonable(dict(getattr(result, "meta", None) or {}))},
                "scene": _jsonable({k: v for k, v in dataclasses.asdict(scene).items()
                                    if k not in ("asset_xml", "worldbody_xml", "textures")}),
                "fall_interval": [fall_start, fall_end] if interval is not None else None,
                "timing": timing, "attempts": report, "index_row": row}
        paths.write_json(f["contacts"], {"records": records, "meta": meta})   # last: marks completion
    except Exception as exc:  # noqa: BLE001
        report.append({"traj_id": tid, "attempt": attempt, "reason": f"{type(exc).__name__}: {exc}",
                       "action": "failed"})
        return {"status": "failed", "row": None, "timing": None, "report": report}
    return {"status": "done", "row": row, "timing": timing, "report": report}


def generate_simfall(cfg, backend=DEFAULT_BACKEND, progress: bool = True) -> pd.DataFrame:
    """Generate (or resume) the SimFall benchmark for ``cfg``; returns the trajectory index.

    ``backend`` provides ``sample_scenario``, ``simulate`` and ``SimulationUnstable`` (and optionally
    ``load_model``): a module name (the default, :mod:`pharl_lib.simfall.backend`) or, for one worker, any object.
    """
    s = cfg.simfall
    root = simfall_root(cfg)
    ctx = {"root": str(root), "seed": int(s.seed), "width": int(s.width), "sim_dt": float(s.sim_dt),
           "duration_s": float(s.duration_s), "max_retries": int(s.max_retries), "backend": backend,
           "look": look_of(s)}
    tasks = plan_tasks(cfg)
    results = []
    todo = []
    for t in tasks:                                    # resume: finished trajectories are read, not redone
        c = _cached(root, t["traj_id"])
        if c is None:
            todo.append(t)
        else:
            results.append(c)
    workers = max(1, min(int(s.workers), len(todo)))
    executor = getattr(s, "executor", "local")
    bar = tqdm(total=len(tasks), initial=len(results), desc="simfall", unit="traj", disable=not progress)
    try:
        if not isinstance(backend, str) or (workers == 1 and executor == "local"):
            for t in todo:
                try:
                    res = make_trajectory(t, ctx)
                except Exception as exc:  # noqa: BLE001  (one trajectory's error never stops the world)
                    res = _failed(t["traj_id"], f"{type(exc).__name__}: {exc}")
                results.append(res)
                bar.update(1)
        else:
            if executor == "local":   # spawned local processes re-import the calling script
                check_main_guard("the SimFall generator", "simfall.workers")
            # spawned local processes or Dask workers (pharl_lib/executors.py): each starts clean and makes
            # its own EGL context; a lost worker's trajectories are redone, and one that still fails is
            # recorded as failed.
            for i, res, exc in run_jobs(partial(make_trajectory, ctx=ctx), todo, executor, workers):
                if exc is not None:
                    res = _failed(todo[i]["traj_id"], f"worker: {type(exc).__name__}: {exc}")
                results.append(res)
                bar.update(1)
    finally:
        bar.close()

    results = _settle_failures(root, tasks, results)
    rows = [r["row"] for r in results if r["row"] is not None]
    index = pd.DataFrame(rows, columns=INDEX_COLUMNS).sort_values("traj_id").reset_index(drop=True)
    index = _typed_index(index)
    report = pd.DataFrame([x for r in results for x in r["report"]], columns=REPORT_COLUMNS)
    report = report.sort_values(["traj_id", "attempt"]).reset_index(drop=True)
    timing = pd.DataFrame([r["timing"] for r in results if r["timing"] is not None], columns=TIMING_COLUMNS)
    timing = timing.sort_values("traj_id").reset_index(drop=True)
    failures = _failure_rows(results)
    paths.write_csv(root / "report.csv", report)
    paths.write_csv(root / "timing.csv", timing)
    if len(failures):
        paths.write_csv(root / "failures.csv", failures)
    elif (root / "failures.csv").exists():     # a resumed world whose failures are now generated
        (root / "failures.csv").unlink()
    require("simfall", len(tasks), "simfall.counts asks for no trajectories")
    if not len(index):
        (root / "index.csv").unlink(missing_ok=True)    # no index: the next call generates again
        first = failures.iloc[0]
        reason = " ".join(str(first["reason"]).split())
        raise EmptyStageInput(
            f"simfall: none of the {len(tasks)} trajectories could be generated; see the world {shown(root)} "
            f"(simfall.seed = {int(s.seed)}): the first failure is {first['traj_id']} ({reason}); every attempt "
            f"is listed in {shown(root / 'report.csv')}")
    paths.write_csv(root / "index.csv", index)
    if len(failures):
        failed = failures["traj_id"].tolist()
        warnings.warn(f"simfall: {len(failed)} trajectories could not be generated ({', '.join(failed[:5])}"
                      f"{', ...' if len(failed) > 5 else ''}); the index holds the other {len(index)}; see "
                      f"{paths.relpath(root / 'failures.csv')}")
    return index


def _failed(tid: str, reason: str) -> dict:
    """The result of a trajectory whose task raised (outside the attempts :func:`make_trajectory` records)."""
    return {"status": "failed", "row": None, "timing": None,
            "report": [{"traj_id": tid, "attempt": -1, "reason": reason, "action": "failed"}]}


def _settle_failures(root: Path, tasks: list[dict], results: list[dict]) -> list[dict]:
    """Results in task order; a failed trajectory whose files are complete after all (its worker died after
    the last write) is read back as cached, and the partial files of every other failed one are removed."""
    by_tid = {}
    for r in results:
        tid = r["row"]["traj_id"] if r["row"] is not None else r["report"][-1]["traj_id"]
        if r["status"] == "failed":
            cached = _cached(root, tid)
            if cached is not None:
                r = cached
            else:
                for f in _files(root, tid).values():
                    f.unlink(missing_ok=True)
        by_tid[tid] = r
    return [by_tid[t["traj_id"]] for t in tasks if t["traj_id"] in by_tid]


def _failure_rows(results: list[dict]) -> pd.DataFrame:
    """One row per failed trajectory (task order): its last recorded attempt, reason and action."""
    rows = [r["report"][-1] for r in results if r["status"] == "failed"]
    return pd.DataFrame(rows, columns=REPORT_COLUMNS).reset_index(drop=True)


def _typed_index(df: pd.DataFrame) -> pd.DataFrame:
    df = df.copy()
    for c in ("traj_id", "dataset", "subject", "video", "split", "meta"):
        df[c] = df[c].fillna("").astype(str)
    for c in ("n_frames", "width", "height"):
        df[c] = df[c].astype("int64")
    df["fps"] = df["fps"].astype("float64")
    for c in ("fall_start", "fall_end"):
        df[c] = pd.to_numeric(df[c]).astype("Int64")
    for c in ("fall", "head_contact"):
        df[c] = df[c].map(lambda v: str(v).lower() in ("true", "1")).astype(bool)
    return df[INDEX_COLUMNS]


def read_simfall_index(path: Path | str) -> pd.DataFrame:
    """Read an ``index.csv`` written by :func:`generate_simfall` with the index's dtypes."""
    df = pd.read_csv(path, dtype={"traj_id": str, "dataset": str, "subject": str, "video": str, "split": str,
                                  "meta": str}, keep_default_na=False, na_values={"fall_start": [""], "fall_end": [""]})
    missing = [c for c in INDEX_COLUMNS if c not in df.columns]
    if missing:
        raise ValueError(f"{path}: not a SimFall index (missing columns {missing})")
    return _typed_index(df)


def load_simfall_index(cfg, backend=DEFAULT_BACKEND, progress: bool = True) -> pd.DataFrame:
    """The SimFall index for ``cfg``, generating the benchmark first if its ``index.csv`` is missing."""
    path = simfall_root(cfg) / "index.csv"
    if path.exists():
        return read_simfall_index(path)
    return generate_simfall(cfg, backend=backend, progress=progress)
