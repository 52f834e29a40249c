"""CAUCAFall reader (Eraso Guerrero et al., Data in Brief 45:108610, 2022; Mendeley 7w7fccy7ky v4/v5).

Accepted layout (docs/datasets.md §3): ``Subject.N/<activity>/`` folders found at the root or up to
three levels below it (``Dataset CAUCAFall/CAUCAFall/Subject.N/...`` as unzipped), each holding one
``<Stem>.avi`` (e.g. ``FallBackwardsS1.avi``), one ``<prefix><number>.png`` + ``.txt`` pair per frame
and ``classes.txt``. Subjects are sorted numerically (``Subject.10`` after ``Subject.9``); ``Subject N``
and ``Subject_N`` spellings are accepted. Activities are the ten documented folders (5 ``Fall *``,
``Hop``, ``Kneel``, ``Pick up object``, ``Sit down``, ``Walk``), matched case/space-insensitively.

Label: the folder (``Fall *`` = fall). Per-frame labels come from the TXT files (``<class> cx cy w h``,
class id mapped through ``classes.txt``: ``nofall``/``fall``), ordered by the number in their name, so
name mismatches (``cas200091 - copia.png`` / ``sals800096a.txt``) do not matter. TXT k (0-based) labels
AVI frame k; the AVI is one frame shorter than the PNG/TXT sequence, so the extra trailing label is
dropped (recorded in ``meta``; a difference other than 0 or 1 is reported). Fall interval = the first
contiguous class-1 run ``[fall_start, fall_end)`` (it starts part-way through the fall, neither onset
nor impact: ``meta["interval_kind"]``).
"""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pandas as pd

from .common import (LayoutError, Report, check_root, index_frame, natural_key, norm_name, rel_posix,
                     scan_or_report, video_row)

DATASET = "caucafall"
ACTIVITIES = {"fallbackwards": "Fall_backwards", "fallforward": "Fall_forward", "fallleft": "Fall_left",
              "fallright": "Fall_right", "fallsitting": "Fall_sitting", "hop": "Hop", "kneel": "Kneel",
              "pickupobject": "Pick_up_object", "sitdown": "Sit_down", "walk": "Walk"}
LAYOUTS = ("'Dataset CAUCAFall/CAUCAFall/Subject.N/<activity>/<Stem>.avi' + per-frame PNG/TXT (v4/v5 zip)",
           "'Subject.N/<activity>/...' directly under the root")
_SUBJECT_RE = re.compile(r"^subject[\s._]*(\d+)$", re.IGNORECASE)
_NUM_RE = re.compile(r"(\d+)")


def find_subjects(root: Path, max_depth: int = 3) -> list[tuple[int, Path]]:
    out = []

    def walk(d: Path, depth: int):
        kids = sorted((c for c in d.iterdir() if c.is_dir()), key=lambda p: natural_key(p.name))
        subs = [(int(_SUBJECT_RE.match(c.name).group(1)), c) for c in kids if _SUBJECT_RE.match(c.name)]
        out.extend(subs)
        if depth < max_depth:
            for c in kids:
                if not _SUBJECT_RE.match(c.name):
                    walk(c, depth + 1)
    if _SUBJECT_RE.match(root.name):
        return [(int(_SUBJECT_RE.match(root.name).group(1)), root)]
    walk(root, 1)
    return sorted(out, key=lambda t: (t[0], natural_key(t[1].as_posix())))


def read_frame_labels(folder: Path, report: Report) -> dict:
    """Per-frame labels of one activity folder: ``{"labels": int8 (K,) 0/1/-1 unknown, "n_png", "n_txt"}``."""
    classes_path = folder / "classes.txt"
    fall_id = 1
    names = None
    if classes_path.is_file():
        names = [ln.strip().lower() for ln in classes_path.read_text(errors="replace").splitlines() if ln.strip()]
        if "fall" in names:
            fall_id = names.index("fall")
        else:
            report.add(classes_path, f"classes.txt {names} has no 'fall' entry; class 1 read as fall", "assumed")
    txts: dict[int, Path] = {}
    for p in sorted(folder.glob("*.txt"), key=lambda p: natural_key(p.name)):
        if p.name.lower() == "classes.txt":
            continue
        m = _NUM_RE.search(p.stem)
        if not m:
            report.add(p, "label file name has no frame number", "skipped")
            continue
        k = int(m.group(1))
        if k in txts:
            report.add(p, f"duplicate file: label for frame number {k} already read from {txts[k].name}", "skipped")
            continue
        txts[k] = p
    pngs = {}
    for p in folder.glob("*.png"):
        m = _NUM_RE.search(p.stem)
        if m:
            k = int(m.group(1))
            if k in pngs:
                report.add(p, f"duplicate file: frame number {k} already present as {pngs[k].name}", "skipped")
            else:
                pngs[k] = p
    labels = []
    bad = []
    for k in sorted(txts):
        p = txts[k]
        try:
            first = next((ln for ln in p.read_text(errors="replace").splitlines() if ln.strip()), "")
        except OSError:
            first = ""
        parts = first.split()
        try:
            cid = int(float(parts[0]))
            ok = len(parts) == 5 and all(np.isfinite(float(v)) for v in parts[1:])
        except (ValueError, IndexError):
            cid, ok = None, False
        if cid is None or (names is not None and not 0 <= cid < len(names)) or (names is None and cid not in (0, 1)):
            bad.append(p.name)
            labels.append(-1)
            continue
        if not ok:
            bad.append(p.name)
        labels.append(1 if cid == fall_id else 0)
    if bad:
        more = ", ..." if len(bad) > 3 else ""
        report.add(folder, f"{len(bad)} malformed label file(s) ({', '.join(bad[:3])}{more});"
                   " unreadable class ids left unknown", "repaired")
    nums = sorted(txts)
    gaps = [a + 1 for a, b in zip(nums, nums[1:]) if b - a > 1]
    if gaps:
        report.add(folder, f"frame numbering has {len(gaps)} gap(s) (first missing {gaps[0]}); labels kept in "
                   "numeric order (label k -> AVI frame k)", "assumed")
    return {"labels": np.asarray(labels, dtype=np.int8), "n_png": len(pngs), "n_txt": len(txts),
            "number_gaps": gaps[:10]}


def _runs(mask: np.ndarray) -> list[list[int]]:
    """[start, end) of each run of True."""
    m = np.concatenate([[False], mask.astype(bool), [False]])
    d = np.diff(m.astype(np.int8))
    return [[int(a), int(b)] for a, b in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1))]


def read_caucafall(root, timestamps: dict | None = None, **_options) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Read a CAUCAFall root → (index, report). See the module docstring for the accepted layout."""
    root = check_root(root, DATASET)
    report = Report(DATASET, root)
    subjects = find_subjects(root)
    if not subjects:
        raise LayoutError(f"{root}: no CAUCAFall 'Subject.N' folder found; tried: " + "; ".join(LAYOUTS))
    rows = []
    seen: dict[int, Path] = {}
    for num, sdir in subjects:
        if num in seen:
            report.add(sdir, f"duplicate subject folder (Subject.{num} already read from {report.rel(seen[num])})",
                       "skipped")
            continue
        seen[num] = sdir
        acts_seen: dict[str, Path] = {}
        for adir in sorted((c for c in sdir.iterdir() if c.is_dir()), key=lambda p: natural_key(p.name)):
            act = ACTIVITIES.get(norm_name(adir.name))
            if act is None:
                if norm_name(adir.name).startswith("fall") or list(adir.glob("*.avi")):
                    act = re.sub(r"\s+", "_", adir.name.strip())
                    report.add(adir, "unknown activity folder; label from its name", "assumed")
                else:
                    report.add(adir, "unknown folder (not a CAUCAFall activity)", "skipped")
                    continue
            if act in acts_seen:
                report.add(adir, f"duplicate activity folder ({act} already read from {report.rel(acts_seen[act])})",
                           "skipped")
                continue
            acts_seen[act] = adir
            avis = sorted((p for p in adir.iterdir() if p.is_file() and p.suffix.lower() == ".avi"),
                          key=lambda p: natural_key(p.name))
            if not avis:
                report.add(adir, "no AVI video in the activity folder", "skipped")
                continue
            want = norm_name(act) + f"s{num}"
            avis.sort(key=lambda p: (norm_name(p.stem) != want, natural_key(p.name)))
            for extra in avis[1:]:
                report.add(extra, f"duplicate file: a second video in the folder ({avis[0].name} read)", "skipped")
            vpath = avis[0]
            scan = scan_or_report(vpath, report)
            if scan is None:
                continue
            fall = act.lower().startswith("fall")
            fl = read_frame_labels(adir, report)
            labels = fl["labels"]
            meta = {"source": "caucafall", "subject_number": num, "activity": act, "n_png": fl["n_png"],
                    "number_gaps": fl["number_gaps"],
                    "n_labels": int(len(labels)), "interval_kind": "class-1 run (part-way through the fall)"}
            fs = fe = None
            if len(labels) == 0:
                report.add(adir, "no per-frame label files: fall interval unknown", "assumed")
            else:
                extra_n = len(labels) - scan.n_frames
                meta["labels_minus_frames"] = int(extra_n)
                if extra_n not in (0, 1):
                    if extra_n > 1:
                        report.add(adir, f"{len(labels)} label files for {scan.n_frames} decoded AVI frames: the "
                                   f"{extra_n} trailing labels dropped", "repaired")
                    else:
                        report.add(adir, f"{len(labels)} label files for {scan.n_frames} decoded AVI frames: the "
                                   f"last {-extra_n} frames have no label", "assumed")
                lab = labels[:scan.n_frames]
                runs = _runs(lab == 1)
                meta["fall_runs"] = runs
                if fall:
                    if runs:
                        fs, fe = runs[0]
                        if len(runs) > 1:
                            report.add(adir, f"{len(runs)} separate class-1 runs; the first is the fall interval",
                                       "assumed")
                    else:
                        report.add(adir, "fall video without class-1 frames: interval unknown", "assumed")
                elif runs:
                    report.add(adir, f"class-1 frames in an ADL video ({sum(b - a for a, b in runs)}); label kept "
                               "from the folder", "assumed")
            rows.append(video_row(traj_id=f"{DATASET}-S{num}-{act}", dataset=DATASET, subject=f"S{num}",
                                  video=rel_posix(vpath, root), scan=scan, fall=fall, fall_start=fs, fall_end=fe,
                                  meta=meta))
    return index_frame(rows, timestamps), report.frame()
