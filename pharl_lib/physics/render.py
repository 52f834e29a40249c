"""Offscreen rendering of MuJoCo models: fast visual settings, a frame renderer, camera geometry.

Shared by the SimFall generator (:mod:`pharl_lib.simfall.generate`) and the labeller's view of what it
simulated (:mod:`pharl_lib.physics.labeller_view`).

Rendering runs on ``MUJOCO_GL=egl`` (set by ``import pharl_lib``), which on a machine without a GPU is
Mesa's software rasteriser: shadows, reflections and multisampling are turned off and the offscreen
buffer is the image size (with them on it is >10x slower; ``docs/physics.md`` §6).
"""
from __future__ import annotations

import numpy as np

import pharl_lib  # noqa: F401  (sets MUJOCO_GL before mujoco is imported)
import mujoco  # noqa: E402

# Low-poly tessellation of builtin geoms (capsules, spheres): barely visible at SimFall's sizes.
QUALITY = {"shadowsize": 0, "offsamples": 0, "numslices": 12, "numstacks": 6, "numquads": 1}


def visual_xml(width: int, height: int, scene=None) -> str:
    """The ``<visual>`` element for fast software rendering at ``width`` x ``height``.

    With ``scene`` (a :class:`~pharl_lib.simfall.scene.Scene`) the headlight follows its lighting.
    """
    q = " ".join(f'{k}="{v}"' for k, v in QUALITY.items())
    head = ""
    if scene is not None and "headlight" in scene.meta:
        h = scene.meta["headlight"]
        head = (f'<headlight active="{int(h["active"])}" ambient="{" ".join(map(str, h["ambient"]))}" '
                f'diffuse="{" ".join(map(str, h["diffuse"]))}" specular="{" ".join(map(str, h["specular"]))}"/>')
    return (f'<visual><quality {q}/><global offwidth="{int(width)}" offheight="{int(height)}"/>'
            f'{head}</visual>')


_GL: dict = {}   # one offscreen GL context per process, reused by every FrameRenderer (making one is slow)


def gl_context() -> "mujoco.GLContext":
    """This process's offscreen GL context, made on the first call and reused after; made current."""
    ctx = _GL.get("ctx")
    if ctx is None:
        ctx = mujoco.GLContext(64, 64)    # offscreen rendering uses the MjrContext's own framebuffer
        _GL["ctx"] = ctx
    ctx.make_current()
    return ctx


class FrameRenderer:
    """Render RGB frames of one model from a named camera.

    The quality settings are enforced on ``model`` before the GL resources are made, so a model compiled
    without :func:`visual_xml` renders just as fast. ``headlight`` (dict with ``ambient``, ``diffuse``,
    ``specular``, ``active``; e.g. ``scene.meta["headlight"]``) overrides the model's headlight.
    One GL context is shared by all renderers of a process (each has its own MuJoCo render context and
    offscreen framebuffer); use a renderer from the thread that made it.
    """

    def __init__(self, model: "mujoco.MjModel", width: int, height: int, camera: str = "cam",
                 headlight: dict | None = None):
        self.model = model
        self.width, self.height = int(width), int(height)
        self.camera = camera
        cam_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
        if cam_id < 0:
            raise ValueError(f"model has no camera named {camera!r}")
        vis = model.vis
        vis.quality.shadowsize = 0
        vis.quality.offsamples = 0
        vis.quality.numslices = QUALITY["numslices"]
        vis.quality.numstacks = QUALITY["numstacks"]
        vis.quality.numquads = QUALITY["numquads"]
        vis.global_.offwidth = self.width
        vis.global_.offheight = self.height
        if headlight is not None:
            vis.headlight.active = int(headlight.get("active", 1))
            for k in ("ambient", "diffuse", "specular"):
                if k in headlight:
                    getattr(vis.headlight, k)[:] = headlight[k]
        gl_context()
        self._con = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_50.value)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, self._con)
        self._scn = mujoco.MjvScene(model, maxgeom=max(1000, 2 * model.ngeom))
        self._opt = mujoco.MjvOption()
        self._cam = mujoco.MjvCamera()
        self._cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._cam.fixedcamid = cam_id
        self._rect = mujoco.MjrRect(0, 0, self.width, self.height)
        self._buf = np.empty((self.height, self.width, 3), dtype=np.uint8)

    def _draw(self, data: "mujoco.MjData", out: np.ndarray) -> np.ndarray:
        if self._con is None:
            raise RuntimeError("FrameRenderer is closed")
        gl_context()
        mujoco.mjv_updateScene(self.model, data, self._opt, None, self._cam, mujoco.mjtCatBit.mjCAT_ALL.value,
                               self._scn)
        flags = self._scn.flags
        flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
        flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
        flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = False
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, self._con)
        out[:] = self.draw_scene()[::-1]              # GL rows run bottom-up
        return out

    def draw_scene(self) -> np.ndarray:
        """Render the scene as the last update left it and read it back, nothing else (no scene update, no
        copy): the GL work of one frame, which ``benchmarks/bench_simfall.py`` times as the bound of
        :meth:`render_trajectory`. Returns the renderer's own buffer, uint8 (H, W, 3), rows bottom-up."""
        mujoco.mjr_render(self._rect, self._scn, self._con)
        mujoco.mjr_readPixels(self._buf, None, self._rect, self._con)
        return self._buf

    def render(self, data: "mujoco.MjData") -> np.ndarray:
        """Render the current state of ``data`` (kinematics already computed): RGB uint8 (H, W, 3), a new array."""
        return self._draw(data, np.empty((self.height, self.width, 3), dtype=np.uint8))

    def render_qpos(self, data: "mujoco.MjData", qpos: np.ndarray) -> np.ndarray:
        """Set ``qpos``, run ``mj_forward`` and render: RGB uint8 (H, W, 3)."""
        data.qpos[:] = qpos
        mujoco.mj_forward(self.model, data)
        return self.render(data)

    def render_trajectory(self, data: "mujoco.MjData", qpos: np.ndarray) -> np.ndarray:
        """Render every row of ``qpos`` (T, nq): uint8 (T, H, W, 3). Only kinematics is computed per frame."""
        out = np.empty((len(qpos), self.height, self.width, 3), dtype=np.uint8)
        for t, q in enumerate(qpos):
            data.qpos[:] = q
            mujoco.mj_kinematics(self.model, data)     # positions are all a camera needs
            mujoco.mj_camlight(self.model, data)
            self._draw(data, out[t])
        return out

    def close(self) -> None:
        if self._con is not None:
            gl_context()
            self._con.free()
            self._con = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __del__(self):
        try:
            self.close()
        except Exception:  # noqa: BLE001  (interpreter shutdown)
            pass


def look_at(pos: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Camera x and y axes (MuJoCo cameras look along their -z) for a camera at ``pos`` aimed at ``target``."""
    fwd = target - pos
    fwd = fwd / np.linalg.norm(fwd)
    up = np.array([0.0, 0.0, 1.0])
    x = np.cross(fwd, up)
    if np.linalg.norm(x) < 1e-6:           # looking straight down
        x = np.array([1.0, 0.0, 0.0])
    x = x / np.linalg.norm(x)
    y = np.cross(x, fwd)
    return x, y


def project_points(model: "mujoco.MjModel", data: "mujoco.MjData", points: np.ndarray, width: int, height: int,
                   camera: str = "cam") -> np.ndarray:
    """Pixel coordinates (..., 3) = (col, row, depth) of world points (..., 3) seen by a fixed camera.

    ``data`` must hold the camera pose (any ``mj_kinematics`` + ``mj_camlight``/``mj_forward`` after
    loading; world-fixed cameras do not move). Points behind the camera get depth <= 0.
    """
    cid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
    if cid < 0:
        raise ValueError(f"model has no camera named {camera!r}")
    R = data.cam_xmat[cid].reshape(3, 3)
    p = (np.asarray(points, dtype=np.float64) - data.cam_xpos[cid]) @ R      # camera frame, looks along -z
    depth = -p[..., 2]
    f = 0.5 * height / np.tan(np.radians(model.cam_fovy[cid]) / 2)           # focal length, px
    with np.errstate(divide="ignore", invalid="ignore"):
        col = 0.5 * width + f * p[..., 0] / depth
        row = 0.5 * height - f * p[..., 1] / depth
    return np.stack([col, row, depth], axis=-1)


def in_view_fraction(model, data, points: np.ndarray, width: int, height: int, camera: str = "cam") -> float:
    """Fraction of frames whose points (T, K, 3) all project inside the image (in front of the camera)."""
    pix = project_points(model, data, points, width, height, camera)
    ok = (pix[..., 2] > 0.05) & (pix[..., 0] >= 0) & (pix[..., 0] < width) & (pix[..., 1] >= 0) & (pix[..., 1] < height)
    return float(ok.all(axis=-1).mean()) if len(ok) else 0.0
