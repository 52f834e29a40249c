"""Le2i fall detection dataset reader (Charfi et al., JEI 2013; ImViA / UBFC).

Accepted layouts (docs/datasets.md §1), found anywhere up to three folders below the root:

- official ``FallDataset.zip``: ``<Scene>/Videos/video (N).avi`` + ``<Scene>/Annotation_files/video (N).txt``
  for the four annotated scenes, ``Lecture room/`` and ``Office/`` holding the AVIs directly;
- Kaggle mirror ``tuyenldvn/falldataset-imvia`` v2: the same with a doubled ``<Scene>/<Scene>/`` level
  (``Lecture_room/Lecture room/``).

Scene folders are matched by normal form (case, spaces, underscores ignored), so ``Lecture room`` and
``Lecture_room`` are one scene; both annotation spellings ``Annotation_files`` / ``Annotations_files``
(Coffee_room_02) are probed. Videos are keyed by (scene, N) since numbering continues across paired
scenes; a second file with the same key is a duplicate (reported, skipped).

Annotation grammar: line 1 = fall start, line 2 = fall end (1-based, inclusive), then
``frame,code,x1,y1,x2,y2`` rows. ``0``/``0`` header = no fall. A header-less file (first line already a
row) gives no label: with the default ``counting="annotations"`` it is read as no-fall and reported
``assumed`` (``meta["label"] = "unknown"``). ``counting="paper"`` reproduces the paper's Table 1: every
video of the four annotated scenes is a fall, Lecture room / Office are no-fall. Lecture room and
Office have no annotations; in the default counting they are no-fall with ``meta["label"] =
"unannotated"`` (docs: do not assume they are fall-free; use OmniFall's labels when that matters).
Frames: ``fall_start = start - 1``, ``fall_end = end`` (0-based, half-open), checked against the
decoded frame count (the AVIs' container counts are not trusted).
"""
from __future__ import annotations

import re
from pathlib import Path

import pandas as pd

from .common import (LayoutError, Report, check_root, index_frame, natural_key, norm_name, rel_posix,
                     scan_or_report, video_row)

DATASET = "le2i"
SCENES = {"coffeeroom01": "Coffee_room_01", "coffeeroom02": "Coffee_room_02", "home01": "Home_01",
          "home02": "Home_02", "lectureroom": "Lecture_room", "office": "Office"}
ANNOTATED_SCENES = ("Coffee_room_01", "Coffee_room_02", "Home_01", "Home_02")
ANNOTATION_DIRS = ("annotationfiles", "annotationsfiles")
LAYOUTS = ("official zip '<Scene>/Videos/video (N).avi' + '<Scene>/Annotation_files/'",
           "Kaggle mirror '<Scene>/<Scene>/Videos/...' (doubled scene level)",
           "scene folders holding 'video (N).avi' directly (Lecture room, Office)")
_VIDEO_RE = re.compile(r"^video\s*\(\s*(\d+)\s*\)(.*)$", re.IGNORECASE)
COUNTINGS = ("annotations", "paper")


def parse_annotation(text: str) -> dict:
    """Parse one ``video (N).txt``.

    Returns ``{"kind": "fall"|"nofall"|"headerless"|"malformed"|"empty", "start", "end" (1-based, or
    None), "rows" (valid box rows), "bad_rows" (line numbers), "notes"}``.
    """
    lines = [(i + 1, ln.strip()) for i, ln in enumerate(text.replace("\r\n", "\n").replace("\r", "\n").split("\n"))]
    lines = [(i, ln) for i, ln in lines if ln]
    out = {"kind": "empty", "start": None, "end": None, "rows": 0, "bad_rows": [], "notes": []}
    if not lines:
        out["notes"].append("empty annotation file")
        return out

    def as_int(s):
        try:
            v = float(s)
        except ValueError:
            return None
        return int(v) if v.is_integer() else None

    head = []
    k = 0
    while k < len(lines) and len(head) < 2 and "," not in lines[k][1]:
        vals = [as_int(v) for v in lines[k][1].split()]
        if not vals or any(v is None for v in vals):
            break
        head.extend(vals)
        k += 1
    if not head:
        out["kind"] = "headerless"
        out["notes"].append("no header (first line is a data row): fall label unknown")
    elif len(head) == 1:
        out["kind"] = "malformed"
        out["notes"].append(f"header has one value ({head[0]}), two expected")
        out["start"] = head[0]
    else:
        if len(head) > 2:
            out["notes"].append(f"header has {len(head)} values, first two used")
        s, e = head[0], head[1]
        out["start"], out["end"] = s, e
        if s == 0 and e == 0:
            out["kind"] = "nofall"
        elif s > 0 and e >= s:
            out["kind"] = "fall"
        else:
            out["kind"] = "malformed"
            out["notes"].append(f"header start {s} / end {e} is not a valid interval")
    for lineno, ln in lines[k:]:
        parts = [p.strip() for p in ln.split(",")]
        if len(parts) == 6 and all(as_int(p) is not None for p in parts):
            out["rows"] += 1
        else:
            out["bad_rows"].append(lineno)
    return out


def _children(d: Path):
    try:
        return sorted((p for p in d.iterdir()), key=lambda p: natural_key(p.name))
    except OSError:
        return []


def find_scenes(root: Path, max_depth: int = 3) -> list[tuple[str, Path, bool]]:
    """(canonical scene, content folder, doubled) for each scene folder under ``root``; ``content`` is
    the inner ``<Scene>/<Scene>`` folder when the scene level is doubled."""
    found = []

    def walk(d: Path, depth: int):
        for c in _children(d):
            if not c.is_dir():
                continue
            scene = SCENES.get(norm_name(c.name))
            if scene is not None:
                inner = [g for g in _children(c) if g.is_dir() and norm_name(g.name) == norm_name(c.name)]
                found.append((scene, inner[0] if inner else c, bool(inner)))
            elif depth < max_depth:
                walk(c, depth + 1)
    walk(root, 1)
    return found


def read_le2i(root, counting: str = "annotations", timestamps: dict | None = None,
              **_options) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Read a Le2i root → (index, report). ``counting``: "annotations" (default) or "paper"."""
    if counting not in COUNTINGS:
        raise ValueError(f"le2i counting {counting!r} not in {COUNTINGS}")
    root = check_root(root, DATASET)
    report = Report(DATASET, root)
    scenes = find_scenes(root)
    if not scenes:
        raise LayoutError(f"{root}: no Le2i scene folder found (scenes {sorted(SCENES.values())}); tried: "
                          + "; ".join(LAYOUTS))
    rows = []
    seen: dict[tuple[str, int], Path] = {}
    used: set[Path] = set()
    for scene, content, doubled in scenes:
        places = [content] + ([content.parent] if doubled else [])      # mixed nesting: probe both levels
        vdirs = [c for d in places for c in _children(d) if c.is_dir() and norm_name(c.name) == "videos"]
        vdir = vdirs[0] if vdirs else content
        for extra in vdirs[1:]:
            report.add(extra, f"second Videos/ folder for {scene} ({report.rel(vdir)} read)", "skipped")
        adirs = [c for d in places for c in _children(d) if c.is_dir() and norm_name(c.name) in ANNOTATION_DIRS]
        annotated = scene in ANNOTATED_SCENES
        ann: dict[int, Path] = {}
        for adir in adirs:
            for p in _children(adir):
                if p.suffix.lower() != ".txt":
                    continue
                m = _VIDEO_RE.match(p.stem)
                if not m:
                    report.add(p, "annotation file name is not 'video (N).txt'", "skipped")
                    continue
                n = int(m.group(1))
                if m.group(2).strip() or n in ann:
                    report.add(p, f"duplicate annotation for video ({n})", "skipped")
                    continue
                ann[n] = p
        if annotated and not adirs:
            report.add(content, "no Annotation_files/ or Annotations_files/ folder in an annotated scene",
                       "assumed")
        videos: dict[int, Path] = {}
        for p in _children(vdir):
            if not p.is_file() or p.suffix.lower() != ".avi":
                continue
            used.add(p.resolve())
            m = _VIDEO_RE.match(p.stem)
            if not m:
                report.add(p, "video name is not 'video (N).avi'", "skipped")
                continue
            n = int(m.group(1))
            if m.group(2).strip():   # 'video (12) (1).avi', 'video (12) - copia.avi'
                report.add(p, f"duplicate file: copy of video ({n})", "skipped")
                continue
            if (scene, n) in seen:
                report.add(p, f"duplicate file: {scene} video ({n}) already read from {report.rel(seen[(scene, n)])}",
                           "skipped")
                continue
            seen[(scene, n)] = p
            videos[n] = p
        for n in sorted(set(ann) - set(videos)):
            report.add(ann[n], "annotation without a video (orphan)", "skipped")
        for n in sorted(videos):
            p = videos[n]
            scan = scan_or_report(p, report)
            if scan is None:
                continue
            meta = {"source": "le2i", "scene": scene, "number": n, "layout": "doubled" if doubled else "single",
                    "counting": counting}
            fall, fs, fe = False, None, None
            if annotated:
                a = ann.get(n)
                if a is None:
                    report.add(p, "annotation file missing: fall label unknown, read as no-fall", "assumed")
                    meta["label"] = "unknown"
                else:
                    try:
                        parsed = parse_annotation(a.read_text(errors="replace"))
                    except OSError as exc:
                        parsed = {"kind": "empty", "start": None, "end": None, "rows": 0, "bad_rows": [],
                                  "notes": [f"cannot read ({exc})"]}
                    meta.update(annotation=rel_posix(a, root), header=[parsed["start"], parsed["end"]],
                                box_rows=parsed["rows"])
                    if parsed["bad_rows"]:
                        b = parsed["bad_rows"]
                        report.add(a, f"{len(b)} malformed row(s) ignored (lines {', '.join(map(str, b[:5]))}"
                                   f"{', ...' if len(b) > 5 else ''})", "repaired")
                    kind = parsed["kind"]
                    meta["label"] = kind
                    if kind == "fall":
                        s, e = parsed["start"], parsed["end"]
                        fall = True
                        meta.update(fall_start_1based=s, fall_end_1based=e)
                        if s > scan.n_frames:
                            report.add(a, f"fall start {s} beyond the {scan.n_frames} decoded frames: interval "
                                       "unknown", "assumed")
                        else:
                            if e > scan.n_frames:
                                report.add(a, f"fall end {e} beyond the {scan.n_frames} decoded frames: clipped",
                                           "repaired")
                            fs, fe = s - 1, min(e, scan.n_frames)
                    elif kind == "nofall":
                        pass
                    elif kind == "malformed" and (parsed["start"] or 0) > 0:
                        fall = True
                        report.add(a, "; ".join(parsed["notes"]) + ": read as a fall with unknown interval",
                                   "assumed")
                    else:
                        meta["label"] = "unknown"
                        why = "; ".join(parsed["notes"]) or kind
                        report.add(a, f"{why}: read as no-fall", "assumed")
                if counting == "paper" and not fall:
                    fall = True
                    meta["paper_counting_override"] = True
            else:
                meta["label"] = "unannotated"
            rows.append(video_row(traj_id=f"{DATASET}-{scene}-video_({n})", dataset=DATASET, subject="",
                                  video=rel_posix(p, root), scan=scan, fall=fall, fall_start=fs, fall_end=fe,
                                  meta=meta))
    for p in sorted(root.rglob("*")):
        if p.is_file() and p.suffix.lower() == ".avi" and p.resolve() not in used:
            report.add(p, "video outside any known Le2i scene/Videos folder (unknown layout)", "skipped")
    return index_frame(rows, timestamps), report.frame()
