"""Test motion: a humanoid that stands, is pushed and falls (ground-truth joints + ground-truth contacts).

Used by the physics tests and the labelling benchmarks (``benchmarks/bench_labels.py``,
``benchmarks/bench_dask_labels.py``), which must not need the SimFall generator.
"""
from __future__ import annotations

import mujoco
import numpy as np

from ..seeding import rng as make_rng
from . import humanoid as H
from . import retarget as RT
from .contacts import ContactRecorder


def synthetic_fall(stature: float = 1.75, mass: float = 72.5, fps: float = 30.0, duration_s: float = 3.0,
                   release_s: float = 1.0, direction: str = "backward", seed: int = 0, dt: float = 0.002,
                   limp_gain: float = 0.05, fall: bool = True) -> dict:
    """Simulate a standing humanoid that (``fall=True``) is released at ``release_s`` with a push and
    falls nearly limp (gains x ``limp_gain``). Returns ``{"joints" (T, 17, 3) site positions at ``fps``,
    "records" (ground-truth contact descriptors, source "window"), "fps", "camera_pos"}``."""
    g = make_rng(seed, "synthetic-fall", direction)
    spec = H.build_humanoid(stature, mass)
    m = H.load_model(H.compose_model_xml(spec, timestep=dt))
    d = mujoco.MjData(m)
    mujoco.mj_resetData(m, d)
    d.eq_active[:] = 1
    rec = ContactRecorder(m)
    sid = RT.site_ids(m)
    thorax = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "thorax")
    push = {"backward": (-1, 0), "forward": (1, 0), "left": (0, 1), "right": (0, -1)}[direction]
    push = np.array([*push, 0.0]) * g.uniform(180, 260)
    n = int(round(duration_s / dt))
    frame_every = 1.0 / fps
    joints = []
    next_frame = 0.0
    gains = m.actuator_gainprm[:, 0].copy(), m.actuator_biasprm[:, 1].copy(), m.actuator_biasprm[:, 2].copy()
    d.ctrl[:] = 0.0
    for k in range(n):
        t = k * dt
        if t >= next_frame - 1e-9:
            mujoco.mj_kinematics(m, d)
            joints.append(d.site_xpos[sid].copy())
            next_frame += frame_every
        if fall and abs(t - release_s) < dt / 2:
            d.eq_active[:] = 0
            m.actuator_gainprm[:, 0] = gains[0] * limp_gain
            m.actuator_biasprm[:, 1] = gains[1] * limp_gain
            m.actuator_biasprm[:, 2] = gains[2] * limp_gain
        d.xfrc_applied[thorax, :3] = push if (fall and release_s <= t < release_s + 0.15) else 0.0
        mujoco.mj_step(m, d)
        rec.record(d)
    return {"joints": np.array(joints[:int(round(duration_s * fps))], dtype=np.float32),
            "records": rec.descriptors("window", 0.0), "fps": fps, "camera_pos": np.array([4.0, -3.0, 1.5])}
