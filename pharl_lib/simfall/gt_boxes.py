"""SimFall's ground-truth person boxes: the generator's joints projected through the video's camera.

Used only to measure the video-only person track (:mod:`pharl_lib.data.person_box`) by IoU; the
encoder's input never depends on ground truth.
"""
from __future__ import annotations

import numpy as np

BODY_PAD_M = 0.10     # joints are body-segment centres: pad each by about a limb / head radius


def camera_axes(pos: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Right, up and forward unit vectors of a camera at ``pos`` aimed at ``target`` (z up)."""
    fwd = np.asarray(target, float) - np.asarray(pos, float)
    fwd /= np.linalg.norm(fwd)
    right = np.cross(fwd, [0.0, 0.0, 1.0])
    right = np.array([1.0, 0.0, 0.0]) if np.linalg.norm(right) < 1e-6 else right / np.linalg.norm(right)
    return right, np.cross(right, fwd), fwd


def project(points: np.ndarray, camera: dict, width: int, height: int) -> np.ndarray:
    """Pixel (col, row, depth) (..., 3) of world points (..., 3) for a SimFall ``meta["camera"]``
    (``pos``, ``target``, vertical ``fovy`` in degrees), the pinhole model the renderer uses."""
    right, up, fwd = camera_axes(camera["pos"], camera["target"])
    d = np.asarray(points, float) - np.asarray(camera["pos"], float)
    x, y, depth = d @ right, d @ up, d @ fwd
    f = 0.5 * height / np.tan(np.radians(float(camera["fovy"])) / 2)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.stack([0.5 * width + f * x / depth, 0.5 * height - f * y / depth, depth], axis=-1)


def gt_person_boxes(joints: np.ndarray, camera: dict, width: int, height: int,
                    pad_m: float = BODY_PAD_M) -> np.ndarray:
    """Per-frame boxes (T, 4) x0, y0, x1, y1 of joints (T, 17, 3), each joint padded by ``pad_m``
    metres at its depth, clipped to the image."""
    pix = project(joints, camera, width, height)                          # (T, 17, 3)
    f = 0.5 * height / np.tan(np.radians(float(camera["fovy"])) / 2)
    pad = f * pad_m / np.maximum(pix[..., 2], 1e-3)                       # (T, 17) px
    box = np.stack([(pix[..., 0] - pad).min(1), (pix[..., 1] - pad).min(1),
                    (pix[..., 0] + pad).max(1), (pix[..., 1] + pad).max(1)], axis=-1)
    box[:, [0, 2]] = box[:, [0, 2]].clip(0, width)
    box[:, [1, 3]] = box[:, [1, 3]].clip(0, height)
    return box

