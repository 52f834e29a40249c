"""See what the labeller simulated: render the retargeted humanoid from a video's own camera.

The labeller's world is the floor alone (furniture is not known from video), so the rendering shows
exactly the body and ground the physics labels come from.
"""
from __future__ import annotations

import numpy as np

from . import humanoid as H


def camera_xml(pos, target, fovy: float, name: str = "cam") -> str:
    """An MJCF camera at ``pos`` aimed at ``target`` (vertical field of view ``fovy`` degrees)."""
    from .render import look_at

    pos, target = np.asarray(pos, float), np.asarray(target, float)
    x, y = look_at(pos, target)
    v = lambda a: " ".join(f"{c:.5g}" for c in a)  # noqa: E731
    return f'<camera name="{name}" pos="{v(pos)}" xyaxes="{v(x)} {v(y)}" fovy="{fovy:.5g}"/>'


def render_retargeted(rt, camera: dict, width: int, height: int) -> np.ndarray:
    """Frames (T, H, W, 3) uint8 of a :class:`~pharl_lib.physics.retarget.RetargetResult` seen from
    ``camera`` = ``{"pos", "target", "fovy"}`` (as SimFall's index ``meta`` records it)."""
    import mujoco

    from .render import FrameRenderer, visual_xml

    world = H.DEFAULT_FLOOR + "\n" + camera_xml(camera["pos"], camera["target"], camera.get("fovy", 45.0))
    model = H.load_model(H.compose_model_xml(rt.spec, worldbody_xml=world, visual_xml=visual_xml(width, height)))
    renderer = FrameRenderer(model, width, height, camera="cam")
    try:
        return renderer.render_trajectory(mujoco.MjData(model), np.asarray(rt.qpos))
    finally:
        renderer.close()
