"""SimFall's camera model: blur, sensor noise, night gain and chroma averaging on rendered frames (paper §4.1)."""
from __future__ import annotations

import numpy as np


def _blur3(x: np.ndarray, axis: int, w: float) -> np.ndarray:
    """Separable 3-tap blur [w, 1-2w, w] along ``axis`` with edge replication (float32, a new array)."""
    if w <= 0:
        return x

    def sl(a, b):
        idx = [slice(None)] * x.ndim
        idx[axis] = slice(a, b)
        return tuple(idx)

    y = x * np.float32(1 - 2 * w)
    wf = np.float32(w)
    y[sl(1, None)] += wf * x[sl(None, -1)]
    y[sl(None, -1)] += wf * x[sl(1, None)]
    y[sl(0, 1)] += wf * x[sl(0, 1)]
    y[sl(-1, None)] += wf * x[sl(-1, None)]
    return y


BLOCK_BYTES = 1 << 18    # frames are processed in blocks of about this many bytes per float32 array (cache-sized)


def add_camera_noise(frames: np.ndarray, rng: np.random.Generator, level: float, night: bool = False,
                     chunk: int = 64) -> np.ndarray:
    """A cheap camera model on RGB uint8 frames (T, H, W, 3) or (H, W, 3); returns uint8 of the same shape.

    Per video: slight optical blur, fixed-pattern noise and (night) a gain that lifts the dim image,
    desaturates it towards a bluish-grey IR look and amplifies noise. Per frame: signal-dependent shot
    noise plus read noise with std ``level`` (fraction of full scale; mostly luminance, some colour), a
    small global flicker, and 2x2 chroma averaging for a compressed look. Deterministic given ``rng``
    and ``chunk``: the random numbers are drawn per ``chunk`` frames (flicker, then colour and luminance
    noise), the arithmetic then runs on cache-sized blocks of frames in a channel-planar layout, each
    element through the same float32 operations in the same order as the plain per-chunk computation
    (``tests/test_simfall_scene.py`` checks the frames are bit-identical to it).
    """
    single = frames.ndim == 3
    x_all = frames[None] if single else frames
    if x_all.ndim != 4 or x_all.shape[-1] != 3:
        raise ValueError(f"expected frames (T, H, W, 3), got {frames.shape}")
    t_all, h, w, _ = x_all.shape
    level = float(max(level, 0.0))
    blur = float(rng.uniform(0.12, 0.22))
    if night:
        gain = float(rng.uniform(1.8, 2.6))
        sat = float(rng.uniform(0.1, 0.35))
        tint = (np.array([0.92, 0.97, 1.08], dtype=np.float32) * np.float32(gain))[:, None, None]   # (3, 1, 1)
    else:
        gain, sat, tint = 1.0, 1.0, None
    fixed = rng.normal(0.0, 0.25 * level * gain, (h, w, 1)).astype(np.float32)[:, :, 0]   # fixed-pattern noise
    amp = np.float32(level * gain ** 0.5)
    hh, ww = (h // 2) * 2, (w // 2) * 2
    block = max(1, BLOCK_BYTES // (h * w * 3 * 4))
    out = np.empty_like(x_all)
    for s in range(0, t_all, chunk):
        src = x_all[s:s + chunk]
        t = len(src)
        flicker = (1.0 + rng.normal(0.0, 0.01, (t, 1, 1, 1))).astype(np.float32)
        # mostly luminance noise (shared by the channels), some colour noise; planar views (t, 3 | 1, H, W)
        z = rng.standard_normal((t, h, w, 3), dtype=np.float32)
        z *= np.float32(0.45)
        z = z.transpose(0, 3, 1, 2)
        zl = rng.standard_normal((t, h, w, 1), dtype=np.float32)
        zl *= np.float32(0.8)
        zl = zl.transpose(0, 3, 1, 2)
        for b in range(0, t, block):
            e = min(b + block, t)
            x = np.empty((e - b, 3, h, w), dtype=np.float32)                     # (n, 3, H, W)
            x[...] = src[b:e].transpose(0, 3, 1, 2)
            x *= np.float32(1.0 / 255.0)
            x = _blur3(_blur3(x, 2, blur), 3, blur)
            if night:
                grey = (x[:, 0:1] + x[:, 1:2] + x[:, 2:3]) * np.float32(1 / 3)
                x -= grey
                x *= np.float32(sat)
                x += grey
                x *= tint
            x *= flicker[b:e]                                                    # flicker
            sigma = np.clip(x, 0.0, 1.0)                                         # read + shot noise
            sigma += np.float32(0.5)
            np.sqrt(sigma, out=sigma)
            sigma *= amp
            sigma *= z[b:e] + zl[b:e]
            x += sigma
            x += fixed
            if hh and ww:                                                        # 2x2 chroma averaging
                v = x[:, :, :hh, :ww]
                y = (v[:, 0:1] + v[:, 1:2] + v[:, 2:3]) * np.float32(1 / 3)      # (n, 1, hh, ww)
                c = v - y
                # the 2x2 block mean, summed in the order c.mean(axis=(2, 4)) sums on (t, H/2, 2, W/2, 2, 3)
                cm = (((c[..., 0::2, 0::2] + c[..., 0::2, 1::2]) + c[..., 1::2, 0::2]) + c[..., 1::2, 1::2]) / np.float32(4)
                for i in (0, 1):
                    for j in (0, 1):
                        np.add(y[..., i::2, j::2], cm, out=v[..., i::2, j::2])
            x *= np.float32(255.0)
            x += np.float32(0.5)
            np.clip(x, 0, 255, out=x)
            out[s + b:s + e] = x.transpose(0, 2, 3, 1)                           # float32 -> uint8 as astype
    return out[0] if single else out
