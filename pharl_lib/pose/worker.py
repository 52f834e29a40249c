"""BlazePose jobs, in this process or in the pose environment (``.venv-pose`` from ``envs/pose.lock``).

MediaPipe lives in its own environment (README, "Pose from real video": its ``opencv-contrib-python``
would overwrite the main environment's ``opencv-python-headless`` files), so the main environment runs
it as a subprocess: ``<pose python> -m pharl_lib.pose.worker JOBS.json RESULTS.json``. A job is
``{"id", "out"}`` plus ``"video"`` (a file to decode) or ``"frames"`` (an ``.npy`` of RGB uint8
(T, H, W, 3)) with optional ``"fps"``; each writes ``out`` (a pose ``.npz``) and one result
``{"id", "status": "ok" | "unreadable" | "error", "reason", "seconds", "n_frames", "n_pose"}``.
A failing job never stops the others. Only numpy, OpenCV, tqdm and MediaPipe are imported here.

:func:`run_jobs` picks the backend: in process when ``mediapipe`` imports here, else the pose
environment's python (``$PHARL_POSE_PYTHON``, default ``<repo>/.venv-pose/bin/python``), which
``make pose-env`` creates on first use.
"""
from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from ..paths import REPO
from .blazepose import BlazePose, PoseUnavailable, available, save_pose


BUILD_COMMAND = "make pose-env"   # builds .venv-pose from envs/pose.lock
# MediaPipe / TensorFlow Lite start-up lines on the worker's stderr that are not forwarded (kept for errors)
_NOISE = re.compile(r"[IW]\d{4} |INFO: Created TensorFlow Lite|WARNING: All log messages before absl")


def pose_python() -> Path:
    return Path(os.environ.get("PHARL_POSE_PYTHON", REPO / ".venv-pose" / "bin" / "python"))


def backend_available() -> bool:
    """True when BlazePose can run here or the pose environment already exists (nothing is created)."""
    return available() or pose_python().exists()


def ensure_pose_env() -> Path:
    """The pose environment's python, created with ``make pose-env`` when missing."""
    py = pose_python()
    if py.exists():
        return py
    if "PHARL_POSE_PYTHON" in os.environ:
        raise PoseUnavailable(f"PHARL_POSE_PYTHON={py}: no such interpreter (unset it to use .venv-pose, "
                              f"built by `{BUILD_COMMAND}`)")
    print("pose: creating the pose environment (.venv-pose from envs/pose.lock, a few minutes)", file=sys.stderr)
    res = subprocess.run(["make", "-C", str(REPO), "pose-env"], capture_output=True, text=True)
    if res.returncode != 0 or not py.exists():
        raise PoseUnavailable(f"`{BUILD_COMMAND}` failed (exit {res.returncode}): {res.stderr.strip()[-400:]}")
    return py


def _run_here(jobs: list[dict], progress: bool) -> list[dict]:
    from ..video import VideoError

    bp = BlazePose()
    out = []
    for job in jobs:
        try:
            if "frames" in job:
                frames = np.load(job["frames"], mmap_mode="r")
                fps = float(job.get("fps", 30.0))
                tr = bp.frames(np.asarray(frames), np.arange(len(frames)) / fps)
            else:
                tr = bp.video(job["video"], progress=progress)
            save_pose(job["out"], tr)
            out.append({"id": job["id"], "status": "ok", "reason": "", "seconds": tr.seconds,
                        "n_frames": tr.n_frames, "n_pose": int(tr.detected.sum())})
        except (VideoError, OSError) as exc:
            out.append({"id": job["id"], "status": "unreadable", "reason": str(exc), "seconds": 0.0,
                        "n_frames": 0, "n_pose": 0})
        except Exception as exc:  # noqa: BLE001 (one bad input never stops the batch)
            out.append({"id": job["id"], "status": "error", "reason": f"{type(exc).__name__}: {exc}",
                        "seconds": 0.0, "n_frames": 0, "n_pose": 0})
    return out


def run_jobs(jobs: list[dict], progress: bool = True) -> list[dict]:
    """Run pose jobs (module docstring) here or in the pose environment; returns one result per job."""
    jobs = [{**j, "out": str(j["out"]), **({"video": str(j["video"])} if "video" in j else {}),
             **({"frames": str(j["frames"])} if "frames" in j else {})} for j in jobs]
    if not jobs:
        return []
    if available():
        return _run_here(jobs, progress)
    py = ensure_pose_env()
    with tempfile.TemporaryDirectory(prefix="pharl-pose-") as d:
        jp, rp = Path(d) / "jobs.json", Path(d) / "results.json"
        jp.write_text(json.dumps({"jobs": jobs, "progress": bool(progress)}))
        env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])}
        # a Jupyter kernel's inline matplotlib backend does not exist in the pose environment
        env.pop("MPLBACKEND", None)
        proc = subprocess.Popen([str(py), "-m", "pharl_lib.pose.worker", str(jp), str(rp)], env=env,
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        tail, pending = b"", ""
        for chunk in iter(lambda: os.read(proc.stderr.fileno(), 4096), b""):   # progress, live
            pending += chunk.decode(errors="replace")
            *done, pending = re.split(r"(?<=[\r\n])", pending)           # whole lines (and \r progress updates)
            sys.stderr.write("".join(seg for seg in done if not _NOISE.match(seg)))
            tail = (tail + chunk)[-2000:]
        if pending and not _NOISE.match(pending):
            sys.stderr.write(pending)
        code = proc.wait()
        if code != 0 or not rp.exists():
            last = [ln for ln in tail.decode(errors="replace").replace("\r", "\n").splitlines() if ln.strip()]
            raise PoseUnavailable(f"pose worker ({py}) failed with exit code {code}: "
                                  f"{' | '.join(last[-3:]) or 'no message'} (a broken pose environment: "
                                  f"remove .venv-pose and run `{BUILD_COMMAND}`)")
        return json.loads(rp.read_text())


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 2:
        print("usage: python -m pharl_lib.pose.worker JOBS.json RESULTS.json", file=sys.stderr)
        return 2
    spec = json.loads(Path(argv[0]).read_text())
    results = _run_here(spec["jobs"], spec.get("progress", False))
    Path(argv[1]).write_text(json.dumps(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
