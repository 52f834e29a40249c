"""UR Fall Detection (URFD) reader (Kwolek & Kepski, CMPB 117(3), 2014).

Accepted layout (docs/datasets.md §2): the flat file set served by the authors, found anywhere below
the root: ``fall-NN-cam0.mp4``, ``fall-NN-cam1.mp4`` (falls, two Kinects), ``adl-NN-cam0.mp4`` (ADL,
cam0 only), the per-frame feature/label files ``urfall-cam0-falls.csv`` / ``urfall-cam0-adls.csv``
(no header, 11 columns, LF or CRLF), optional ``<seq>-data.csv`` (sync: frame, ms, SV_total) and
``<seq>-acc.csv``. One trajectory per (sequence, camera) MP4: 30 falls × 2 cameras + 40 ADL = 100.

Per-video label from the name prefix only (``fall-`` / ``adl-``), never from CSV label 1 (ADLs contain
intentional lying). Fall interval (cam0, from the features CSV, joined on frame number): the 0-run
("is falling", always 30 frames) = ``[fall_start, fall_end)``; the first label-1 frame ("lying")
is ``meta["lying_start"]`` (= ``fall_end``). cam1 has no labels and is not synchronised: its interval
is mapped through time (cam0 frame → seconds on the cam0 clock, or the sync file's ms column → nearest
cam1 frame by decoded timestamp). The MP4 previews are 640×240 side-by-side depth|RGB;
``meta["rgb_box"]`` gives the RGB half ``[x, y, w, h]`` when the size says so. PNG-only copies (no MP4)
are reported, not read. Copies such as ``fall-11-data (1).csv`` are duplicates (reported, skipped).
"""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pandas as pd

from .common import (LayoutError, Report, check_root, index_frame, natural_key, rel_posix, scan_or_report,
                     video_row)

DATASET = "urfd"
FEATURE_FILES = ("urfall-cam0-falls.csv", "urfall-cam0-adls.csv")
FEATURE_COLUMNS = ["sequence", "frame", "label", "HeightWidthRatio", "MajorMinorRatio", "BoundingBoxOccupancy",
                   "MaxStdXZ", "HHmaxRatio", "H", "D", "P40"]
LAYOUTS = ("flat author file set '<fall|adl>-NN-cam<0|1>.mp4' + 'urfall-cam0-{falls,adls}.csv'",)
NOMINAL_FPS = 30.0
_VIDEO_RE = re.compile(r"^(fall|adl)-(\d+)-cam([01])(.*)$", re.IGNORECASE)
_SIDE_RE = re.compile(r"^(fall|adl)-(\d+)-(data|acc)(.*)$", re.IGNORECASE)


def parse_features_csv(path: Path, report: Report | None = None) -> pd.DataFrame:
    """Read an ``urfall-cam0-*.csv``: tolerant of CRLF, blank lines, a header line and bad rows
    (reported ``repaired``: row ignored). Returns the 11 named columns, ``frame``/``label`` int."""
    text = Path(path).read_text(errors="replace").replace("\r\n", "\n").replace("\r", "\n")
    recs, bad = [], []
    for lineno, ln in enumerate(text.split("\n"), start=1):
        ln = ln.strip()
        if not ln:
            continue
        parts = [p.strip() for p in ln.split(",")]
        if len(parts) < 3 or not re.match(r"^(fall|adl)-\d+$", parts[0], re.IGNORECASE):
            if lineno == 1 and parts and parts[0].lower() == "sequence":
                continue
            bad.append(lineno)
            continue
        try:
            frame, label = int(float(parts[1])), int(float(parts[2]))
            feats = [float(v) for v in parts[3:11]] + [np.nan] * max(0, 11 - len(parts))
        except ValueError:
            bad.append(lineno)
            continue
        if label not in (-1, 0, 1) or frame < 1:
            bad.append(lineno)
            continue
        recs.append([parts[0].lower(), frame, label, *feats[:8]])
    if bad and report is not None:
        report.add(path, f"{len(bad)} malformed row(s) ignored (lines {', '.join(map(str, bad[:5]))}"
                   f"{', ...' if len(bad) > 5 else ''})", "repaired")
    df = pd.DataFrame(recs, columns=FEATURE_COLUMNS)
    dup = df.duplicated(["sequence", "frame"], keep="first")
    if dup.any() and report is not None:
        report.add(path, f"{int(dup.sum())} duplicate (sequence, frame) row(s), first kept", "repaired")
    return df[~dup].reset_index(drop=True)


def sequence_labels(features: pd.DataFrame) -> dict[str, dict]:
    """Per sequence: first/last frame, gaps, the falling 0-run and lying onset (1-based cam0 frames)."""
    out = {}
    for seq, g in features.groupby("sequence", sort=False):
        g = g.sort_values("frame")
        fr = g["frame"].to_numpy()
        lab = g["label"].to_numpy()
        info = {"first_frame": int(fr[0]), "last_frame": int(fr[-1]), "n_rows": int(len(fr)),
                "gaps": int(np.sum(np.diff(fr) > 1)), "falling": None, "lying_start": None,
                "has_lying": bool((lab == 1).any())}
        ones = np.flatnonzero(lab == 1)
        if len(ones):
            info["lying_start"] = int(fr[ones[0]])
            zeros = np.flatnonzero(lab[:ones[0]] == 0)
            if len(zeros):
                # the contiguous 0-run that ends right before the first lying frame
                j = ones[0] - 1
                k = j
                while k - 1 >= 0 and lab[k - 1] == 0 and fr[k] - fr[k - 1] == 1:
                    k -= 1
                if lab[j] == 0:
                    info["falling"] = [int(fr[k]), int(fr[j])]
        out[seq] = info
    return out


def _scan_files(root: Path, report: Report):
    videos: dict[tuple[str, int, int], Path] = {}
    side: dict[tuple[str, int, str], Path] = {}
    feats: dict[str, Path] = {}
    pngdirs: set[tuple[str, int, int]] = set()
    for p in sorted(root.rglob("*"), key=lambda p: natural_key(p.as_posix())):
        name = p.name
        low = name.lower()
        if p.is_dir():
            m = _VIDEO_RE.match(name)
            if m and "rgb" in low:
                pngdirs.add((m.group(1).lower(), int(m.group(2)), int(m.group(3))))
            continue
        if low in FEATURE_FILES:
            if low in feats:
                report.add(p, f"duplicate file: {low} already read from {report.rel(feats[low])}", "skipped")
            else:
                feats[low] = p
            continue
        if low.startswith("urfall-cam0-") and low.endswith(".csv"):
            report.add(p, f"duplicate file: copy of a features CSV", "skipped")
            continue
        if p.suffix.lower() == ".mp4":
            m = _VIDEO_RE.match(p.stem)
            if not m:
                report.add(p, "video name is not '<fall|adl>-NN-camK.mp4'", "skipped")
                continue
            key = (m.group(1).lower(), int(m.group(2)), int(m.group(3)))
            if m.group(4).strip():
                report.add(p, f"duplicate file: copy of {key[0]}-{key[1]:02d}-cam{key[2]}.mp4", "skipped")
            elif key in videos:
                report.add(p, f"duplicate file: already read from {report.rel(videos[key])}", "skipped")
            else:
                videos[key] = p
            continue
        if p.suffix.lower() == ".csv":
            m = _SIDE_RE.match(p.stem)
            if m:
                key = (m.group(1).lower(), int(m.group(2)), m.group(3).lower())
                if m.group(4).strip() or key in side:
                    report.add(p, "duplicate file: copy of a sync/accelerometer CSV", "skipped")
                else:
                    side[key] = p
    return videos, side, feats, pngdirs


def _sync_ms(path: Path | None) -> dict[int, float]:
    """frame (1-based) → ms from a ``<seq>-data.csv``; {} when absent or unreadable."""
    if path is None:
        return {}
    out = {}
    try:
        for ln in path.read_text(errors="replace").splitlines():
            parts = [p.strip() for p in ln.split(",")]
            if len(parts) >= 2:
                try:
                    out[int(float(parts[0]))] = float(parts[1])
                except ValueError:
                    continue
    except OSError:
        return {}
    return out


def read_urfd(root, timestamps: dict | None = None, **_options) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Read a URFD root → (index, report). See the module docstring for the accepted layout."""
    root = check_root(root, DATASET)
    report = Report(DATASET, root)
    videos, side, feats, pngdirs = _scan_files(root, report)
    if not videos and not feats:
        raise LayoutError(f"{root}: no URFD file found; tried: " + "; ".join(LAYOUTS))
    labels: dict[str, dict] = {}
    for name in FEATURE_FILES:
        if name in feats:
            labels.update(sequence_labels(parse_features_csv(feats[name], report)))
        else:
            report.add(root / name, "features/label CSV missing: fall intervals unknown", "assumed")
    # expected trajectories: every fall in cam0 and cam1, every ADL in cam0 (from the CSVs and the files)
    expected = set(videos)
    for seq in labels:
        kind, n = seq.split("-")[0], int(seq.split("-")[1])
        expected.add((kind, n, 0))
        if kind == "fall":
            expected.add((kind, n, 1))
    scans = {}
    rows = []
    for key in sorted(expected):
        kind, n, cam = key
        seq = f"{kind}-{n:02d}"
        name = f"{seq}-cam{cam}.mp4"
        if key not in videos:
            extra = " (only a PNG folder, not read)" if key in pngdirs else ""
            report.add(root / name, f"missing video{extra}", "skipped")
            continue
        p = videos[key]
        scan = scan_or_report(p, report)
        if scan is None:
            continue
        scans[key] = scan
    for key in sorted(scans):
        kind, n, cam = key
        seq = f"{kind}-{n:02d}"
        scan = scans[key]
        p = videos[key]
        fall = kind == "fall"
        info = labels.get(seq)
        meta = {"source": "urfd", "sequence": seq, "camera": f"cam{cam}",
                "label_source": "file name"}
        if scan.width == 2 * scan.height * 4 // 3 and scan.width % 2 == 0:
            meta["layout"] = "side-by-side depth|rgb"
            meta["rgb_box"] = [scan.width // 2, 0, scan.width // 2, scan.height]
        for s in ("data", "acc"):
            if (kind, n, s) in side:
                meta[f"{s}_csv"] = rel_posix(side[(kind, n, s)], root)
        if cam == 1 and kind == "adl":
            report.add(p, "cam1 video of an ADL sequence (ADLs are cam0 only); read as no-fall", "assumed")
        fs = fe = None
        if info is not None:
            meta.update(csv_first_frame=info["first_frame"], csv_last_frame=info["last_frame"],
                        csv_gaps=info["gaps"], has_lying=info["has_lying"])
        if fall:
            if info is None or info["falling"] is None:
                report.add(p, f"no falling (label 0) run for {seq} in the features CSV: interval unknown", "assumed")
            else:
                a, b = info["falling"]          # 1-based cam0 frames, inclusive
                meta.update(falling_cam0_1based=[a, b], lying_start_cam0_1based=info["lying_start"])
                if cam == 0:
                    fs, fe = a - 1, min(b, scan.n_frames)
                    if b > scan.n_frames:
                        report.add(p, f"falling run ends at frame {b} beyond the {scan.n_frames} decoded frames: "
                                   "clipped", "repaired")
                else:
                    ms = _sync_ms(side.get((kind, n, "data")))
                    cam0 = scans.get((kind, n, 0))

                    def t_of(f1):   # seconds of a 1-based cam0 frame
                        if f1 in ms:
                            return ms[f1] / 1000.0
                        if cam0 is not None and f1 - 1 < cam0.n_frames:
                            return float(cam0.timestamps[f1 - 1] - cam0.timestamps[0])
                        return (f1 - 1) / NOMINAL_FPS
                    ta, tb = t_of(a), t_of(b + 1) if b + 1 <= info["last_frame"] else t_of(b) + 1 / NOMINAL_FPS
                    rel = scan.timestamps - scan.timestamps[0]
                    fs = int(np.argmin(np.abs(rel - ta)))
                    fe = max(fs + 1, int(np.argmin(np.abs(rel - tb))))
                    meta.update(cam1_mapping="cam0 frame -> seconds -> nearest cam1 frame",
                                fall_start_s=round(ta, 4), fall_end_s=round(tb, 4))
                    if fs >= scan.n_frames - 1 and ta > rel[-1]:
                        report.add(p, "falling time after the end of the cam1 video: interval unknown", "assumed")
                        fs = fe = None
        traj = f"{DATASET}-{seq}-cam{cam}"
        rows.append(video_row(traj_id=traj, dataset=DATASET, subject="", video=rel_posix(p, root), scan=scan,
                              fall=fall, fall_start=fs, fall_end=fe, meta=meta))
    return index_frame(rows, timestamps), report.frame()
