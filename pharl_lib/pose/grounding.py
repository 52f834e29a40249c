"""World grounding of a BlazePose track into the docs/design.md §6 motion contract (H36M-17, z up, floor z = 0).

1. **Intrinsics** from the frame size: principal point at the centre, square pixels, focal length
   ``f = (W / 2) / tan(hfov / 2)`` with the horizontal field of view ``hfov`` =
   :data:`DEFAULT_HFOV_DEG` (60 deg, a typical webcam / surveillance lens) unless given.
2. **Root translation** per frame: MediaPipe's world landmarks ``X_k`` are metric, hip-centred and
   camera-aligned, so the camera-frame landmark is ``X_k + t``. ``t`` solves, by weighted linear least
   squares over the landmarks (weights = visibility), the pinhole equations
   ``(u_k - c_x) / f = (X_k,x + t_x) / (X_k,z + t_z)`` and the same for ``v`` (a PnP solve with the
   rotation known); a short running median (:data:`DEFAULT_SMOOTH_FRAMES`) removes single-frame depth spikes.
3. **Gravity and floor** from the feet while the person stands: standing frames are those whose
   ankle-to-shoulder axis is within 20 deg of the up direction (first guessed as the camera's -y, then
   re-estimated from the standing frames); up is the median standing body axis, or the normal of a plane
   fitted through the foot landmarks (heels, toes) of the standing frames when they spread over at least
   0.5 m x 0.3 m (the person walked); the floor is the median over standing frames of the lowest foot
   landmark. Without a standing frame the camera is assumed level and the floor is the 5th percentile
   of the lowest foot landmark (flagged ``no_standing_frames``).
4. **Adapter**: :func:`pharl_lib.pose.skeletons.blazepose33_to_h36m` with the visibilities as confidence.
   Frames without a pose, or whose solve fails, are NaN with conf 0; the labeller's
   :func:`pharl_lib.motion.prepare_motion` fills gaps up to 0.25 s and flags longer ones.
5. **Sanity** (:func:`sanity_flags`): a camera height outside :data:`CAMERA_HEIGHT_RANGE_M` or a standing
   height (the median top-of-head height above the floor over the standing frames) outside
   :data:`STANDING_HEIGHT_RANGE_M` adds ``camera_height_implausible`` / ``standing_height_implausible`` to
   the diagnostics' flags; the pose stage lists them in its ``report.csv``.
6. **Field of view from the standing height** (optional, ``fov_from_stature``): BlazePose's world landmarks
   have a fixed, roughly average-adult scale, so the PnP depth is ``f * H_landmarks / h_pixels``; a focal
   length scaled by :data:`STATURE_PRIOR_M` / the standing height (:func:`hfov_for_stature`) gives the depth
   of a person of the prior's stature. ``"flagged"`` re-grounds with it only when the default earned a
   sanity flag, ``"always"`` every time; ``"off"`` (the pose stage's setting) keeps the default.
"""
from __future__ import annotations

import numpy as np

from ..motion import Motion, validate_motion
from .blazepose import PoseTrack
from .skeletons import BLAZEPOSE33_JOINTS, blazepose33_to_h36m

DEFAULT_HFOV_DEG = 60.0
DEFAULT_SMOOTH_FRAMES = 5
STANDING_ANGLE_DEG = 20.0
MIN_VIS = 0.5
CAMERA_HEIGHT_RANGE_M = (0.5, 4.0)      # plausible mounting heights: a table-top webcam to a ceiling corner
STANDING_HEIGHT_RANGE_M = (1.2, 2.2)    # plausible statures of a standing adult
SANITY_FLAGS = ("camera_height_implausible", "standing_height_implausible")
STATURE_PRIOR_M = 1.70                  # population prior of an adult's stature (SimFall's actors: 1.50-1.95 m)
FOV_FROM_STATURE = ("off", "flagged", "always")
B = {n: i for i, n in enumerate(BLAZEPOSE33_JOINTS)}
FOOT = [B[n] for n in ("l_heel", "r_heel", "l_foot_index", "r_foot_index")]
ANKLES = [B["l_ankle"], B["r_ankle"]]
SHOULDERS = [B["l_shoulder"], B["r_shoulder"]]
HIPS = [B["l_hip"], B["r_hip"]]


def intrinsics(width: int, height: int, hfov_deg: float = DEFAULT_HFOV_DEG) -> np.ndarray:
    """3x3 pinhole matrix for a ``width`` x ``height`` frame with horizontal field of view ``hfov_deg``."""
    if not (0 < hfov_deg < 180):
        raise ValueError(f"hfov_deg must be in (0, 180), got {hfov_deg}")
    f = (width / 2.0) / np.tan(np.radians(hfov_deg) / 2.0)
    return np.array([[f, 0, width / 2.0], [0, f, height / 2.0], [0, 0, 1.0]])


def solve_translation(world, image, weights, K) -> np.ndarray:
    """Camera-frame translation t (3,) with ``world + t`` projecting onto ``image`` (N, 2) under ``K``.

    Weighted linear least squares of the pinhole equations (see the module docstring); NaN when fewer
    than 4 usable landmarks or the solution lies behind the camera.
    """
    X = np.asarray(world, float)
    u = np.asarray(image, float)
    w = np.asarray(weights, float)
    ok = np.isfinite(X).all(1) & np.isfinite(u).all(1) & (w > 0)
    if ok.sum() < 4:
        return np.full(3, np.nan)
    X, u, w = X[ok], u[ok], np.sqrt(w[ok])
    a = (u[:, 0] - K[0, 2]) / K[0, 0]
    b = (u[:, 1] - K[1, 2]) / K[1, 1]
    n = len(X)
    A = np.zeros((2 * n, 3))
    y = np.zeros(2 * n)
    A[:n, 0], A[:n, 2], y[:n] = 1.0, -a, a * X[:, 2] - X[:, 0]
    A[n:, 1], A[n:, 2], y[n:] = 1.0, -b, b * X[:, 2] - X[:, 1]
    ww = np.concatenate([w, w])
    t, *_ = np.linalg.lstsq(A * ww[:, None], y * ww, rcond=None)
    if not np.isfinite(t).all() or t[2] + np.nanmin(X[:, 2]) <= 0.1:
        return np.full(3, np.nan)
    return t


def _running_median(x: np.ndarray, k: int) -> np.ndarray:
    """Centred running median over finite entries of each column (NaN rows stay NaN)."""
    if k <= 1:
        return x
    out = x.copy()
    h = k // 2
    fin = np.isfinite(x).all(1)
    for t in np.flatnonzero(fin):
        lo, hi = max(0, t - h), min(len(x), t + h + 1)
        seg = x[lo:hi][fin[lo:hi]]
        out[t] = np.median(seg, axis=0)
    return out


def _unit(v):
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-9)


def _mid(P, idx):
    return P[:, idx].mean(axis=1)


def estimate_up_and_floor(P_cam: np.ndarray, vis: np.ndarray) -> dict:
    """Gravity (up, unit, camera frame), floor offset and the standing frames; see the module docstring."""
    T = len(P_cam)
    legs_vis = (vis[:, ANKLES + SHOULDERS] >= MIN_VIS).all(1)
    axis = _unit(_mid(P_cam, SHOULDERS) - _mid(P_cam, ANKLES))
    valid = legs_vis & np.isfinite(axis).all(1)
    up = np.array([0.0, -1.0, 0.0])
    cos_th = np.cos(np.radians(STANDING_ANGLE_DEG))
    standing = np.zeros(T, bool)
    for thr in (np.cos(np.radians(45.0)), cos_th, cos_th):    # guess from the camera, then re-estimate
        standing = valid & (axis @ up > thr)
        if standing.sum() < 3:
            break
        up = _unit(np.median(axis[standing], axis=0))
    source = "body_axis"
    if standing.sum() < 3:
        return {"up": np.array([0.0, -1.0, 0.0]), "standing": np.zeros(T, bool), "source": "level_camera",
                "flag": "no_standing_frames"}
    feet = P_cam[standing][:, FOOT].reshape(-1, 3)
    fv = vis[standing][:, FOOT].reshape(-1) >= MIN_VIS
    feet = feet[fv & np.isfinite(feet).all(1)]
    if len(feet) >= 20:
        c = feet - feet.mean(0)
        _, s, vt = np.linalg.svd(c, full_matrices=False)
        spread = s / np.sqrt(len(feet))
        normal = vt[2] * np.sign(vt[2] @ up)
        if 2 * spread[0] >= 0.5 and 2 * spread[1] >= 0.3 and normal @ up > np.cos(np.radians(20)):
            up, source = normal, "foot_plane"
    return {"up": up, "standing": standing, "source": source, "flag": ""}


def rotation_from_up(up) -> np.ndarray:
    """3x3 R (rows: world x, y, z in camera coordinates): z = up, x = the camera's x made horizontal."""
    ez = _unit(np.asarray(up, float))
    ex = np.array([1.0, 0.0, 0.0]) - ez[0] * ez
    if np.linalg.norm(ex) < 1e-6:
        ex = np.array([0.0, 0.0, 1.0]) - ez[2] * ez
    ex = _unit(ex)
    ey = np.cross(ez, ex)
    return np.stack([ex, ey, ez])


def standing_height(joints: np.ndarray, standing: np.ndarray) -> float:
    """Median top-of-head height (m) above the floor of grounded H36M-17 ``joints`` (T, 17, 3) over the
    ``standing`` (T,) frames; NaN without a standing frame with a head."""
    from ..motion import J

    z = np.asarray(joints, float)[np.asarray(standing, bool), J["head"], 2]
    z = z[np.isfinite(z)]
    return float(np.median(z)) if len(z) else float("nan")


def sanity_flags(camera_height_m: float, standing_height_m: float) -> list[str]:
    """The :data:`SANITY_FLAGS` a grounding earns: a camera height outside :data:`CAMERA_HEIGHT_RANGE_M`, a
    standing height outside :data:`STANDING_HEIGHT_RANGE_M` (NaN values are not flagged: no standing frame
    is flagged ``no_standing_frames`` already)."""
    out = []
    lo, hi = CAMERA_HEIGHT_RANGE_M
    if np.isfinite(camera_height_m) and not lo <= camera_height_m <= hi:
        out.append("camera_height_implausible")
    lo, hi = STANDING_HEIGHT_RANGE_M
    if np.isfinite(standing_height_m) and not lo <= standing_height_m <= hi:
        out.append("standing_height_implausible")
    return out


def hfov_for_stature(hfov_deg: float, standing_height_m: float, stature_m: float = STATURE_PRIOR_M) -> float:
    """The horizontal field of view (deg) whose focal length is ``hfov_deg``'s times ``stature_m`` /
    ``standing_height_m``: PnP against landmarks of the measured standing height then places the person
    at the depth a person of ``stature_m`` would have."""
    if not (np.isfinite(standing_height_m) and standing_height_m > 0):
        return float(hfov_deg)
    k = float(stature_m) / float(standing_height_m)
    return float(np.degrees(2 * np.arctan(np.tan(np.radians(hfov_deg) / 2) / k)))


def sanity_reason(flag: str, diag: dict) -> str:
    """A report line's reason for one of :data:`SANITY_FLAGS` of a grounding's diagnostics ``diag``."""
    what, key, (lo, hi) = {"camera_height_implausible": ("camera height", "camera_height_m", CAMERA_HEIGHT_RANGE_M),
                           "standing_height_implausible": ("standing height", "standing_height_m",
                                                           STANDING_HEIGHT_RANGE_M)}[flag]
    return (f"{flag}: grounded {what} {diag[key]:.2f} m outside {lo}-{hi} m "
            f"(field of view {diag['hfov_deg']:.0f} deg)")


def ground_track(track: PoseTrack, hfov_deg: float = DEFAULT_HFOV_DEG, smooth_frames: int = DEFAULT_SMOOTH_FRAMES,
                 name: str = "pose", fov_from_stature: str = "off") -> tuple[Motion, dict]:
    """A :class:`PoseTrack` -> (:class:`pharl_lib.motion.Motion` in the docs/design.md §6 contract, diagnostics).

    Diagnostics: ``hfov_deg``, ``focal_px``, ``up_source`` (``foot_plane`` | ``body_axis`` |
    ``level_camera``), ``up_cam`` (up in camera coordinates, a list of 3), ``camera_tilt_deg`` (angle
    between up and the camera's -y), ``camera_height_m``, ``standing_height_m`` (:func:`standing_height`),
    ``n_standing``, ``pose_share``, ``solved_share``, ``flags`` (list, with :func:`sanity_flags`),
    ``root_cam`` (T, 3) and ``landmarks_world`` (T, 33, 3) in the world frame; ``hfov_source``
    (``given`` | ``standing_height``, see ``fov_from_stature`` in the module docstring) and, when re-grounded,
    ``hfov_given_deg`` and ``flags_given`` (the first grounding's flags).
    """
    if fov_from_stature not in FOV_FROM_STATURE:
        raise ValueError(f"fov_from_stature must be one of {FOV_FROM_STATURE}, got {fov_from_stature!r}")
    m, d = _ground(track, hfov_deg, smooth_frames, name)
    d["hfov_source"] = "given"
    if fov_from_stature == "always" or (fov_from_stature == "flagged" and set(d["flags"]) & set(SANITY_FLAGS)):
        h = hfov_for_stature(hfov_deg, d["standing_height_m"])
        if h != hfov_deg:
            flags = d["flags"]
            m, d = _ground(track, h, smooth_frames, name)
            d.update(hfov_source="standing_height", hfov_given_deg=float(hfov_deg), flags_given=flags)
    return m, d


def _ground(track: PoseTrack, hfov_deg: float, smooth_frames: int, name: str) -> tuple[Motion, dict]:
    """One grounding with a fixed field of view (:func:`ground_track`)."""
    T = track.n_frames
    K = intrinsics(track.width, track.height, hfov_deg)
    tvec = np.full((T, 3), np.nan)
    for t in np.flatnonzero(track.detected):
        tvec[t] = solve_translation(track.world[t], track.image[t], track.visibility[t], K)
    tvec = _running_median(tvec, smooth_frames)
    P_cam = track.world.astype(np.float64) + tvec[:, None, :]
    vis = np.where(np.isfinite(P_cam).all(-1), track.visibility, 0.0)
    g = estimate_up_and_floor(P_cam, vis)
    R = rotation_from_up(g["up"])
    Pw = P_cam @ R.T
    foot_z = np.where(vis[:, FOOT] >= MIN_VIS, Pw[:, FOOT, 2], np.nan)
    with np.errstate(all="ignore"):
        low = np.nanmin(np.where(np.isfinite(foot_z), foot_z, np.inf), axis=1)
    low[~np.isfinite(low)] = np.nan
    flags = [g["flag"]] if g["flag"] else []
    if g["standing"].any() and np.isfinite(low[g["standing"]]).any():
        floor = float(np.nanmedian(low[g["standing"]]))
    elif np.isfinite(low).any():
        floor = float(np.nanpercentile(low, 5))
    elif np.isfinite(Pw).any():
        floor = float(np.nanmin(Pw[..., 2]))
        flags.append("no_visible_feet")
    else:
        floor = 0.0
        flags.append("no_pose")
    Pw[..., 2] -= floor
    joints, conf = blazepose33_to_h36m(Pw, vis)
    joints[~np.isfinite(joints).all(-1)] = np.nan
    conf[~np.isfinite(joints).all(-1)] = 0.0
    m = validate_motion(joints, conf, track.fps, f"pose:{track.model}", name=name)
    stand_h = standing_height(joints, g["standing"])
    flags += sanity_flags(-floor, stand_h) if "no_pose" not in flags else []
    diag = {"hfov_deg": float(hfov_deg), "focal_px": float(K[0, 0]), "up_source": g["source"],
            "up_cam": [float(v) for v in g["up"]],
            "camera_tilt_deg": float(np.degrees(np.arccos(np.clip(-g["up"][1], -1, 1)))),
            "camera_height_m": float(-floor), "standing_height_m": stand_h, "n_standing": int(g["standing"].sum()),
            "pose_share": track.pose_share, "solved_share": float(np.isfinite(tvec).all(1).mean()) if T else 0.0,
            "flags": flags, "root_cam": tvec.astype(np.float32), "landmarks_world": Pw.astype(np.float32),
            "rotation": R}
    return m, diag
