"""Person boxes from the video alone, and person-centred window crops (the clip input of paper §3.5).

All four public datasets film with static cameras, so the person is what differs from the empty
room. :func:`track_person` models the background of one video as the per-pixel temporal median of a
sample of its frames, marks a pixel foreground where its L1 colour difference from that background
exceeds ``k_noise`` times the video's median difference (its camera noise; at least
``min_threshold``), cleans the mask with a morphological opening (frames at least 96 px wide), and takes the bounding box of the
largest connected blob (plus every blob of at least a third of its area, so a limb split off by the
threshold stays in). Frames with no blob keep the nearest detected frame's box (``found`` says which
frames were detected). Nothing here looks at ground truth: SimFall's boxes from projected joints are
only used to measure these (:func:`track_iou_table`, ``benchmarks/person_box_iou.py``).

Known limit: a person who stays still for more than half of the video becomes part of the median
background; the frames where the person is elsewhere then show a "ghost" at that place, and the box
covers both. Crops stay person-centred, only larger.

:func:`window_crop_box` turns the per-frame boxes of one window into one crop (the union of the boxes
over the window, with a margin, grown to the clip's aspect ratio, at least ``min_frac`` of the frame
height): one box per window, so the body's drop within the window stays visible in the clip.
"""
from __future__ import annotations

import numpy as np

MEDIAN_FRAMES = 64        # frames sampled (evenly) for the background median
DETECT_MAX_WIDTH = 320    # detection runs on frames downscaled to at most this width


def _detect_scale(width: int) -> float:
    return min(1.0, DETECT_MAX_WIDTH / float(width))


def track_person(frames: np.ndarray, k_noise: float = 4.0, min_threshold: float = 12.0,
                 min_area_frac: float = 0.001) -> dict:
    """Per-frame person boxes of one static-camera video.

    ``frames``: uint8 (T, H, W, 3). Returns ``{"boxes": float (T, 4) x0, y0, x1, y1 in pixels of the
    input frames (x1, y1 exclusive), "found": bool (T,), "area": float (T,) foreground pixels}``. When
    no frame has a blob, every box is the whole frame and ``found`` is all False.
    """
    import cv2

    frames = np.asarray(frames)
    if frames.ndim != 4 or frames.shape[-1] != 3 or frames.dtype != np.uint8:
        raise ValueError(f"expected uint8 frames (T, H, W, 3), got {frames.dtype} {frames.shape}")
    T, H, W, _ = frames.shape
    sc = _detect_scale(W)
    if sc < 1.0:
        small = np.stack([cv2.resize(f, (max(1, round(W * sc)), max(1, round(H * sc))),
                                     interpolation=cv2.INTER_AREA) for f in frames])
    else:
        small = frames
    h, w = small.shape[1:3]
    pick = np.unique(np.linspace(0, T - 1, min(T, MEDIAN_FRAMES)).round().astype(int))
    bg = _pixel_median(small[pick])                                            # (h, w, 3) int16

    def diff(frame):                           # (h, w) L1 difference over RGB, one frame at a time (in cache)
        a = np.abs(frame.astype(np.int16) - bg)
        return a[..., 0] + a[..., 1] + a[..., 2]

    # the person covers a few per cent of the frame, so the median difference is the camera noise
    threshold = max(min_threshold, k_noise * _median_nonneg_int(np.stack([diff(small[i]) for i in pick])))
    kernel = np.ones((3, 3), np.uint8) if w >= 96 else None
    min_area = max(4, int(min_area_frac * h * w))
    boxes = np.zeros((T, 4))
    found = np.zeros(T, bool)
    area = np.zeros(T)
    for t in range(T):
        mask = (diff(small[t]) > threshold).astype(np.uint8)                   # (h, w)
        if kernel is not None:
            mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, kernel)
        n, _, st, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
        if n <= 1:
            continue
        areas = st[1:, cv2.CC_STAT_AREA]
        big = areas.max()
        if big < min_area:
            continue
        keep = st[1:][areas >= max(min_area, big / 3.0)]
        x0, y0 = keep[:, 0].min(), keep[:, 1].min()
        x1 = (keep[:, 0] + keep[:, 2]).max()
        y1 = (keep[:, 1] + keep[:, 3]).max()
        boxes[t] = np.array([x0, y0, x1, y1], float) / sc
        found[t] = True
        area[t] = float(keep[:, 4].sum()) / (sc * sc)
    if not found.any():
        boxes[:] = [0.0, 0.0, float(W), float(H)]
        return {"boxes": boxes, "found": found, "area": area, "threshold": threshold}
    idx = np.flatnonzero(found)                                                # nearest detected frame
    near = idx[np.clip(np.searchsorted(idx, np.arange(T)), 0, len(idx) - 1)]
    prev = idx[np.clip(np.searchsorted(idx, np.arange(T)) - 1, 0, len(idx) - 1)]
    use_prev = np.abs(prev - np.arange(T)) < np.abs(near - np.arange(T))
    src = np.where(found, np.arange(T), np.where(use_prev, prev, near))
    boxes = boxes[src]
    boxes[:, [0, 2]] = boxes[:, [0, 2]].clip(0, W)
    boxes[:, [1, 3]] = boxes[:, [1, 3]].clip(0, H)
    return {"boxes": boxes, "found": found, "area": area, "threshold": threshold}


LANDMARK_MIN_VISIBILITY = 0.5   # BlazePose landmarks below this visibility are not part of the box
LANDMARK_PAD = 0.12             # per side, as a fraction of the landmark box's larger side: the landmarks are
                                # joint centres (no head top, no body volume), the person's silhouette is larger


def landmark_boxes(image: np.ndarray, visibility: np.ndarray, detected: np.ndarray, width: int, height: int,
                   min_visibility: float = LANDMARK_MIN_VISIBILITY, pad: float = LANDMARK_PAD) -> dict:
    """Per-frame person boxes from a pose track's 2D landmarks (:mod:`pharl_lib.pose.blazepose`).

    ``image`` (T, K, 2) pixel coordinates, ``visibility`` (T, K), ``detected`` (T,). A frame's box is the
    bounding box of its landmarks with at least ``min_visibility`` (all of them when none is that visible),
    grown by ``pad`` of its larger side on each side and clipped to the frame. Returns ``{"boxes": (T, 4),
    "found": (T,) bool}``; frames without a pose get a zero box and ``found`` False.
    """
    xy = np.asarray(image, np.float64)                                        # (T, K, 2)
    vis = np.asarray(visibility, np.float64)                                  # (T, K)
    det = np.asarray(detected, bool) & np.isfinite(xy).all(axis=(1, 2))        # (T,)
    T = len(det)
    boxes = np.zeros((T, 4))
    found = np.zeros(T, bool)
    for t in np.flatnonzero(det):
        keep = vis[t] >= min_visibility
        pts = xy[t][keep] if keep.sum() >= 2 else xy[t]
        x0, y0 = pts.min(0)
        x1, y1 = pts.max(0)
        p = pad * max(x1 - x0, y1 - y0, 1.0)
        b = np.array([x0 - p, y0 - p, x1 + p, y1 + p])
        b[[0, 2]] = b[[0, 2]].clip(0, width)
        b[[1, 3]] = b[[1, 3]].clip(0, height)
        if b[2] - b[0] >= 1 and b[3] - b[1] >= 1:
            boxes[t], found[t] = b, True
    return {"boxes": boxes, "found": found}


def merge_tracks(primary: dict, fallback: dict) -> dict:
    """Per-frame boxes from ``primary`` where it found the person, else from ``fallback`` where it did,
    else from the nearest frame either found (``found`` says where either did). Both are
    ``{"boxes": (T, 4), "found": (T,)}`` of the same frames; ``source`` (T,) records 2 / 1 / 0 for primary /
    fallback / nearest."""
    pb, pf = np.asarray(primary["boxes"], float), np.asarray(primary["found"], bool)
    fb, ff = np.asarray(fallback["boxes"], float), np.asarray(fallback["found"], bool)
    if len(pb) != len(fb):
        raise ValueError(f"tracks of {len(pb)} and {len(fb)} frames cannot be merged")
    boxes = np.where(pf[:, None], pb, fb)
    found = pf | ff
    source = np.where(pf, 2, np.where(ff, 1, 0)).astype(np.int8)
    if found.any() and not found.all():
        idx = np.flatnonzero(found)
        T = len(found)
        pos = np.clip(np.searchsorted(idx, np.arange(T)), 0, len(idx) - 1)
        prev = idx[np.clip(pos - 1, 0, len(idx) - 1)]
        near = idx[pos]
        src = np.where(np.abs(prev - np.arange(T)) < np.abs(near - np.arange(T)), prev, near)
        boxes = np.where(found[:, None], boxes, boxes[src])
    out = dict(fallback)
    out.update({"boxes": boxes, "found": found, "source": source})
    return out


def _pixel_median(x: np.ndarray) -> np.ndarray:
    """``np.median(x, axis=0).astype(np.int16)`` of uint8 frames (n, ...), exactly, by a radix sort of each
    pixel's n values (4x faster than median's partition along the frame axis)."""
    n = len(x)
    if n == 0 or x.dtype != np.uint8:
        return np.median(x, axis=0).astype(np.int16)
    s = np.sort(np.ascontiguousarray(x.reshape(n, -1).T), axis=1, kind="stable")
    k = n // 2
    # median's float mean of the two middle values, truncated by astype, is their integer floor mean
    mid = s[:, k].astype(np.int16) if n % 2 else (s[:, k - 1].astype(np.int16) + s[:, k]) // 2
    return mid.reshape(x.shape[1:])


def _median_nonneg_int(x: np.ndarray) -> float:
    """``float(np.median(x))`` of small non-negative integers, exactly, from their histogram."""
    x = x.ravel()
    if x.size == 0 or x.dtype.kind not in "iu" or x.min() < 0:
        return float(np.median(x))
    c = np.cumsum(np.bincount(x))
    n = x.size

    def kth(k):                                    # the k-th smallest (0-based)
        return float(np.searchsorted(c, k + 1))

    return kth(n // 2) if n % 2 else (kth(n // 2 - 1) + kth(n // 2)) / 2


def window_crop_box(boxes: np.ndarray, frame_size: tuple[int, int], aspect: float, margin: float = 0.25,
                    min_frac: float = 0.35, fit: str = "pad") -> np.ndarray:
    """One crop (x0, y0, x1, y1) for a window from its frames' boxes (K, 4).

    The union of the boxes, grown by ``margin`` of its size on each side, widened or heightened to
    ``aspect`` = width / height, at least ``min_frac`` of the frame height tall, then shifted inside the
    frame. A crop larger than the frame is centred on it and padded at sampling time (``fit="pad"``), or
    shrunk, keeping its aspect, to the largest crop the frame holds (``fit="inside"``: no invented pixels).
    """
    W, H = frame_size
    b = np.asarray(boxes, float).reshape(-1, 4)
    x0, y0 = b[:, 0].min(), b[:, 1].min()
    x1, y1 = b[:, 2].max(), b[:, 3].max()
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    bw, bh = max(x1 - x0, 1.0) * (1 + 2 * margin), max(y1 - y0, 1.0) * (1 + 2 * margin)
    bh = max(bh, bw / aspect, min_frac * H)
    if fit == "inside":
        bh = min(bh, H, W / aspect)
    elif fit != "pad":
        raise ValueError(f"crop fit {fit!r} is not 'pad' or 'inside'")
    bw = bh * aspect
    x0, y0 = cx - bw / 2, cy - bh / 2

    def inside(lo, size, full):
        if size >= full:
            return (full - size) / 2
        return float(np.clip(lo, 0, full - size))

    x0, y0 = inside(x0, bw, W), inside(y0, bh, H)
    return np.array([x0, y0, x0 + bw, y0 + bh])


def crop_resize(frame: np.ndarray, box: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """``frame`` (H, W, 3) cut to ``box`` (x0, y0, x1, y1, may leave the frame: edge pixels repeat) and
    resized to ``size`` = (width, height), by one affine warp (area-like anti-aliasing for large cuts)."""
    import cv2

    out_w, out_h = size
    x0, y0, x1, y1 = (float(v) for v in box)
    sx, sy = out_w / (x1 - x0), out_h / (y1 - y0)
    src = frame
    s = min(sx, sy)
    if s < 0.5:                                  # bilinear averages 2 px; a centred box filter covers the rest
        k = (max(1, int(1 / s) - 1)) | 1         # odd, so the filter does not shift the image
        if k > 1:
            src = cv2.blur(frame, (k, k))
    M = np.array([[sx, 0.0, -x0 * sx + 0.5 * sx - 0.5], [0.0, sy, -y0 * sy + 0.5 * sy - 0.5]])
    return cv2.warpAffine(src, M, (out_w, out_h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


BOX_FEATURES = ("height", "width", "aspect", "centre_y", "min_height", "max_aspect", "height_change",
                "centre_y_change", "max_drop")


def window_box_features(boxes: np.ndarray, t0, t1, frame_height: float) -> np.ndarray:
    """The geometry of the person track in each window, (W, len(BOX_FEATURES)), lengths in frame heights.

    Per window ``[t0, t1)`` of one video's per-frame boxes (T, 4): mean height, width, aspect (w/h) and
    centre height, the smallest height, the widest aspect, the change of height and of centre from the
    first to the last frame, and the largest frame-to-frame fall of the box top. A reference for what the
    person crop alone gives away: a lying person has a wide, low box.
    """
    b = np.asarray(boxes, dtype=np.float64) / float(frame_height)           # (T, 4)
    h = np.maximum(b[:, 3] - b[:, 1], 1e-6)
    w = b[:, 2] - b[:, 0]
    cy = (b[:, 1] + b[:, 3]) / 2
    out = np.zeros((len(t0), len(BOX_FEATURES)))
    for i, (a, e) in enumerate(zip(np.asarray(t0, int), np.asarray(t1, int))):
        e = min(max(e, a + 1), len(b))
        a = min(a, e - 1)
        hh, ww, cc, top = h[a:e], w[a:e], cy[a:e], b[a:e, 1]
        drop = np.diff(top).max() if e - a > 1 else 0.0
        out[i] = (hh.mean(), ww.mean(), (ww / hh).mean(), cc.mean(), hh.min(), (ww / hh).max(),
                  hh[-1] - hh[0], cc[-1] - cc[0], drop)
    return out


def box_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Intersection over union of boxes (..., 4) x0, y0, x1, y1 (broadcast)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    iw = np.clip(np.minimum(a[..., 2], b[..., 2]) - np.maximum(a[..., 0], b[..., 0]), 0, None)
    ih = np.clip(np.minimum(a[..., 3], b[..., 3]) - np.maximum(a[..., 1], b[..., 1]), 0, None)
    inter = iw * ih
    area = lambda x: np.clip(x[..., 2] - x[..., 0], 0, None) * np.clip(x[..., 3] - x[..., 1], 0, None)  # noqa: E731
    union = area(a) + area(b) - inter
    return np.where(union > 0, inter / np.maximum(union, 1e-12), 0.0)


def track_iou_table(index, boxes_dir, joints_dir) -> "pd.DataFrame":
    """Per trajectory: the person track's IoU with the ground-truth boxes (median and 10th percentile
    over frames), the share of frames where the track found the person, and the trajectory's domain.

    ``boxes_dir``: the clip stage's ``boxes/`` folder (``<traj_id>.npz`` from the person track);
    ``joints_dir``: the generator's ``joints/`` folder. Trajectories without both files are skipped.
    """
    import json
    from pathlib import Path

    import pandas as pd

    from ..simfall.gt_boxes import gt_person_boxes


    rows = []
    for r in index.itertuples(index=False):
        bf, jf = Path(boxes_dir) / f"{r.traj_id}.npz", Path(joints_dir) / f"{r.traj_id}.npz"
        if not (bf.exists() and jf.exists()):
            continue
        tr = np.load(bf)
        joints = np.load(jf)["joints"]
        n = min(len(tr["boxes"]), len(joints))
        meta = json.loads(r.meta) if isinstance(r.meta, str) else {}
        gt = gt_person_boxes(joints[:n], meta["camera"], int(r.width), int(r.height))
        iou = box_iou(tr["boxes"][:n], gt)
        rows.append({"traj_id": r.traj_id, "domain": meta.get("domain", ""), "fall": bool(r.fall),
                     "iou_median": float(np.median(iou)), "iou_q10": float(np.quantile(iou, 0.1)),
                     "found": float(tr["found"][:n].mean())})
    return pd.DataFrame(rows)


def crop_statistics(clip_windows, index, boxes_dir=None) -> "pd.DataFrame":
    """How large the window crops are in their frames, per dataset: median, 10th and 90th percentile of
    crop width / frame width and crop height / frame height, and (with ``boxes_dir``, the clip stage's
    ``boxes/``) of the person's share of the crop height (the mean box height over the window's frames /
    the crop height). ``clip_windows``: the clip stage's ``clips_windows.csv`` (crop boxes in source pixels);
    ``index``: the trajectory index (frame sizes)."""
    from pathlib import Path

    import pandas as pd

    w = clip_windows[clip_windows.get("clip_ok", True).astype(bool)] if "clip_ok" in clip_windows else clip_windows
    size = index.set_index("traj_id")[["width", "height", "dataset"]]
    w = w.join(size, on="traj_id", rsuffix="_index")
    ds = w["dataset_index"] if "dataset_index" in w else w["dataset"]
    cw = (w.crop_x1 - w.crop_x0) / w.width
    ch = (w.crop_y1 - w.crop_y0) / w.height
    fill = pd.Series(np.nan, index=w.index)
    if boxes_dir is not None:
        for tid, rows in w.groupby("traj_id").groups.items():
            f = Path(boxes_dir) / f"{tid}.npz"
            if not f.exists():
                continue
            with np.load(f) as z:
                b, ts = z["boxes"], z["timestamps"]
            rel = ts - ts[0]
            for r in rows:
                sel = (rel >= w.at[r, "start_s"]) & (rel < w.at[r, "end_s"]) if "end_s" in w else slice(None)
                bh = (b[sel, 3] - b[sel, 1]).mean() if np.any(sel) else np.nan
                fill[r] = bh / (w.at[r, "crop_y1"] - w.at[r, "crop_y0"])
    out = []
    for d in sorted(set(ds)):
        m = (ds == d).to_numpy()
        row = {"dataset": d, "windows": int(m.sum())}
        for name, v in (("crop_w_frac", cw[m]), ("crop_h_frac", ch[m]), ("person_h_in_crop", fill[m])):
            v = v.dropna()
            for q, tag in ((0.5, "median"), (0.1, "p10"), (0.9, "p90")):
                row[f"{name}_{tag}"] = float(v.quantile(q)) if len(v) else np.nan
        out.append(row)
    return pd.DataFrame(out)
