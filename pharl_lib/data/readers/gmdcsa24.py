"""GMDCSA-24 reader (Alam et al., Data in Brief 57:110892, 2024).

Accepted version / layout (docs/datasets.md §4):

- v2.1 = GitHub ``ekramalam/GMDCSA24-A-Dataset-for-Human-Fall-Detection-in-Videos`` HEAD ``5abac76``:
  ``Subject N/{ADL,Fall}/NN.mp4`` with ``Subject N/ADL.csv`` and ``Subject N/Fall.csv`` whose header is
  ``File Name,Length (seconds),Time of Recording,Attire,Description, Classes``. Fully parsed.
- v2.0 (no ``Classes`` column) and the early ``Actor N/`` layout (``fall.csv`` spellings,
  ``File Name,Length,Description``): read with the label from the folder only; the missing fall
  interval is reported as ``assumed``.

Per clip: label = folder (``Fall/`` vs ``ADL/``); fall interval = the ``Fall``/``Falling`` items of
``Classes`` in seconds, converted to frames with the clip's **decoded timestamps** (the clips have a
variable frame rate; 30 fps is nominal only). In almost every clip the fall item runs to the clip end
(onset + time on the floor); only its start (onset) is informative: when the item ends at the clip's
``Length`` (or its decoded end) ``fall_end`` is the clip's last frame + 1 and ``meta["fall_end_is_clip_end"]``
is true. The ``Classes`` grammar is parsed by a tolerant tokenizer (:func:`parse_classes`)
that repairs every malformed entry listed in the documentation and reports each repair.
CSV rows whose clip is not on disk are reported ``skipped`` (missing video); clips on disk that no
CSV row names are read with the folder label and reported ``assumed``.
"""
from __future__ import annotations

import re
from pathlib import Path

import pandas as pd

from .common import (LayoutError, Report, check_root, index_frame, natural_key, rel_posix,
                     scan_or_report, video_row)

DATASET = "gmdcsa24"
LAYOUTS = ("v2.1 'Subject N/{ADL,Fall}/NN.mp4' + 'Subject N/{ADL,Fall}.csv' (Classes column)",
           "v2.0 'Subject N/...' without a Classes column",
           "early 'Actor N/{ADL,Fall}/...' + '{ADL,Fall,fall}.csv'")
_SUBJECT_RE = re.compile(r"^(subject|actor)[\s_]*(\d+)$", re.IGNORECASE)
_CLASSES = ("ADL", "Fall")
FALL_LABELS = ("fall", "falling")

_TOKEN_RE = re.compile(r"(?P<num>\d+(?:\.\d+)?|\.\d+)|(?P<word>[A-Za-z]+)|(?P<p>[()\[\];:,])|(?P<ws>\s+)|(?P<other>.)")


def parse_classes(text: str) -> tuple[list[dict], list[str]]:
    """Tolerant parse of a ``Classes`` field.

    Grammar: ``;``-separated items ``Label[ (XX)][a to b; c to d]`` (seconds). Returns
    ``(items, notes)``: items ``{"label", "direction" (or None), "intervals": [[a, b], ...]}``, and one
    note per repair (stray ``:``, missing ``)`` / ``]`` / ``to``, start > end, item without interval).
    """
    items: list[dict] = []
    notes: list[str] = []
    cur: dict | None = None
    label_open = False          # the current item's label may still take words
    paren = False
    bracket = False
    nums: list[float] = []
    saw_to = False
    paren_words: list[str] = []

    def finish_interval():
        nonlocal nums, saw_to
        if cur is None:
            nums, saw_to = [], False
            return
        if len(nums) == 2:
            a, b = nums
            if not saw_to:
                notes.append(f"{cur['label']}: missing 'to' in interval [{a:g} {b:g}], read as {a:g}-{b:g}")
            if a > b:
                notes.append(f"{cur['label']}: interval start > end [{a:g} to {b:g}], interval dropped")
            else:
                cur["intervals"].append([a, b])
        elif nums:
            notes.append(f"{cur['label']}: malformed interval {nums}, dropped")
        nums, saw_to = [], False

    def close_paren(reason: str | None):
        nonlocal paren, paren_words
        if paren and reason:
            notes.append(f"{cur['label']}: {reason}")
        if cur is not None and paren_words:
            cur["direction"] = " ".join(paren_words).upper()
        paren, paren_words = False, []

    def end_item():
        nonlocal cur, bracket, label_open
        if cur is None:
            return
        if paren:
            close_paren("missing ')'")
        if bracket:
            finish_interval()
            notes.append(f"{cur['label']}: missing ']'")
            bracket = False
        if not cur["intervals"] and not cur.get("_had_bracket"):
            notes.append(f"{cur['label']}: item without an interval")
        cur.pop("_had_bracket", None)
        items.append(cur)
        cur = None
        label_open = False

    for m in _TOKEN_RE.finditer(text or ""):
        kind = m.lastgroup
        tok = m.group()
        if kind == "ws":
            continue
        if kind == "word":
            if tok.lower() == "to" and bracket:
                saw_to = True
                continue
            if paren:
                paren_words.append(tok)
                continue
            if cur is not None and label_open:
                cur["label"] += " " + tok
                continue
            end_item()
            cur = {"label": tok, "direction": None, "intervals": []}
            label_open = True
            continue
        if kind == "num":
            if bracket:
                nums.append(float(tok))
            else:
                notes.append(f"stray number {tok!r} outside brackets, ignored")
            continue
        if kind == "p":
            if tok == "(":
                if cur is None:
                    notes.append("'(' before any label, ignored")
                    continue
                label_open = False
                paren = True
            elif tok == ")":
                if paren:
                    close_paren(None)
                else:
                    notes.append("stray ')', ignored")
            elif tok == "[":
                if cur is None:
                    notes.append("'[' before any label, ignored")
                    continue
                if paren:
                    close_paren("missing ')'")
                if bracket:
                    finish_interval()
                label_open = False
                bracket = True
                cur["_had_bracket"] = True
            elif tok == "]":
                if bracket:
                    finish_interval()
                    bracket = False
                else:
                    notes.append("stray ']', ignored")
            elif tok == ";":
                if bracket:
                    finish_interval()
                else:
                    end_item()
            elif tok == ":":
                notes.append("stray ':', ignored")
            elif tok == ",":
                notes.append("stray ',', ignored")
            continue
        notes.append(f"unexpected character {tok!r}, ignored")
    end_item()
    return items, notes


def fall_items(items: list[dict]) -> list[dict]:
    return [it for it in items if it["label"].strip().lower() in FALL_LABELS]


def read_csv_rows(csv_path: Path, report: Report) -> tuple[list[dict], bool]:
    """Rows of one ``ADL.csv`` / ``Fall.csv``: dicts with file, length, time, attire, description,
    classes (raw, or None when the version has no such column). Returns (rows, has_classes)."""
    try:
        text = csv_path.read_text(encoding="utf-8-sig", errors="replace")
    except OSError as exc:
        report.add(csv_path, f"cannot read annotation file ({exc})", "skipped")
        return [], False
    lines = [ln.rstrip("\r") for ln in text.split("\n")]
    while lines and not lines[-1].strip():
        lines.pop()
    if not lines:
        report.add(csv_path, "empty annotation file", "skipped")
        return [], False
    header = [h.strip().lower() for h in lines[0].split(",")]
    if not header or not header[0].startswith("file"):
        report.add(csv_path, f"unknown header {lines[0]!r}", "skipped")
        return [], False
    has_classes = header[-1] == "classes"
    n_fields = len(header)
    rows = []
    for lineno, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        parts = line.split(",")
        where = f"line {lineno}"
        if not parts[0].strip():
            report.add(csv_path, f"{where}: no file name, line ignored", "skipped")
            continue
        if len(parts) < n_fields:
            report.add(csv_path, f"{where}: {len(parts)} fields, {n_fields} expected; missing fields left empty",
                       "repaired")
            parts = parts + [""] * (n_fields - len(parts))
        elif len(parts) > n_fields:
            # extra commas can only come from the free-text description: join them back
            report.add(csv_path, f"{where}: {len(parts)} fields, {n_fields} expected; extra commas joined "
                       f"into the description", "repaired")
            keep_left = n_fields - 2 if has_classes else n_fields - 1
            tail = 1 if has_classes else 0
            mid = ",".join(parts[keep_left:len(parts) - tail])
            parts = parts[:keep_left] + [mid] + (parts[-1:] if tail else [])
        rec = {"line": lineno, "file": parts[0].strip(), "length": parts[1].strip() if n_fields > 1 else ""}
        if n_fields >= 6:
            rec.update(time=parts[2].strip(), attire=parts[3].strip(), description=parts[4].strip())
        else:
            rec.update(time="", attire="", description=parts[-1].strip() if n_fields > 2 else "")
        rec["classes"] = parts[-1].strip() if has_classes else None
        rows.append(rec)
    return rows, has_classes


def _length_s(text: str):
    m = re.search(r"\d+(?:\.\d+)?", text or "")
    return float(m.group()) if m else None


def _clip_key(name: str):
    m = re.match(r"^\s*(\d+)", name)
    return int(m.group(1)) if m else None


def find_subjects(root: Path) -> list[tuple[int, str, Path]]:
    """(number, kind 'subject'|'actor', folder) of each subject folder in ``root`` (or one level down)."""
    def scan(d: Path):
        out = []
        for p in sorted(d.iterdir(), key=lambda p: natural_key(p.name)):
            m = _SUBJECT_RE.match(p.name)
            if p.is_dir() and m:
                out.append((int(m.group(2)), m.group(1).lower(), p))
        return out
    subs = scan(root)
    if not subs:
        for child in sorted(root.iterdir(), key=lambda p: natural_key(p.name)):
            if child.is_dir():
                subs = scan(child)
                if subs:
                    break
    return subs


def _find_child(folder: Path, name: str, is_dir: bool):
    for p in sorted(folder.iterdir()):
        if p.name.lower() == name.lower() and p.is_dir() == is_dir:
            return p
    return None


def read_gmdcsa24(root, timestamps: dict | None = None, **_options) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Read a GMDCSA-24 root → (index, report). See the module docstring for the accepted layouts."""
    root = check_root(root, DATASET)
    report = Report(DATASET, root)
    subjects = find_subjects(root)
    if not subjects:
        raise LayoutError(f"{root}: no GMDCSA-24 layout found; tried: " + "; ".join(LAYOUTS))
    rows = []
    seen_subjects: dict[int, Path] = {}
    for num, kind, sdir in subjects:
        if num in seen_subjects:
            report.add(sdir, f"duplicate subject folder (subject {num} already read from "
                       f"{report.rel(seen_subjects[num])})", "skipped")
            continue
        seen_subjects[num] = sdir
        subject = f"S{num}"
        if kind == "actor":
            report.add(sdir, "early 'Actor N' layout (pre-v2.0): label from folder only", "assumed")
        for cls in _CLASSES:
            is_fall = cls == "Fall"
            csv_path = _find_child(sdir, f"{cls}.csv", is_dir=False)
            vdir = _find_child(sdir, cls, is_dir=True)
            clips: dict[int, Path] = {}
            if vdir is not None:
                mp4s = [p for p in sorted(vdir.iterdir(), key=lambda p: natural_key(p.name))
                        if p.is_file() and p.suffix.lower() == ".mp4"]
                for p in mp4s:                       # plain 'NN.mp4' first
                    if re.fullmatch(r"\d+", p.stem):
                        clips[int(p.stem)] = p
                for p in mp4s:                       # then copies such as '02 (1).mp4'
                    if re.fullmatch(r"\d+", p.stem):
                        continue
                    k = _clip_key(p.stem)
                    if k is None:
                        report.add(p, "clip name is not NN.mp4", "skipped")
                    elif k in clips:
                        report.add(p, f"duplicate file: copy of clip {k:02d} ({clips[k].name} read)", "skipped")
                    else:
                        clips[k] = p
                        report.add(p, f"clip name is not NN.mp4; read as clip {k:02d}", "assumed")
            ann: dict[int, dict] = {}
            has_classes = False
            if csv_path is None:
                if vdir is not None:
                    report.add(sdir / f"{cls}.csv", "annotation file missing; labels from the folder", "assumed")
            else:
                recs, has_classes = read_csv_rows(csv_path, report)
                if recs and not has_classes:
                    report.add(csv_path, "no 'Classes' column (v2.0 or earlier): fall interval unknown", "assumed")
                for rec in recs:
                    k = _clip_key(rec["file"])
                    if k is None:
                        report.add(csv_path, f"line {rec['line']}: file name {rec['file']!r} not NN.mp4, line ignored",
                                   "skipped")
                        continue
                    if k in ann:
                        report.add(csv_path, f"line {rec['line']}: duplicate row for clip {k:02d}, ignored", "skipped")
                        continue
                    ann[k] = rec
            for k in sorted(set(ann) | set(clips)):
                rec = ann.get(k)
                where = f"{cls}/{k:02d}"
                csv_rel = report.rel(csv_path) if csv_path is not None else ""
                items, notes = ([], [])
                if rec is not None and rec["classes"] is not None:
                    items, notes = parse_classes(rec["classes"])
                    for it in items:
                        if it["label"].strip().lower() == "fall":
                            notes.append("label 'Fall' read as 'Falling'")
                    ends = [iv[1] for it in items for iv in it["intervals"]]
                    lcsv = _length_s(rec["length"])
                    if ends and lcsv is not None and lcsv > 3 * max(ends) + 1:
                        report.add(csv_path, f"line {rec['line']} ({where}): Length {rec['length']!r} s but intervals "
                                   f"end at {max(ends):g} s (typo); Length not used", "assumed")
                    for n in notes:
                        report.add(csv_path, f"line {rec['line']} ({where}): {n}", "repaired")
                if k not in clips:
                    report.add(sdir / cls / f"{k:02d}.mp4", f"missing video (named in {csv_rel} line {rec['line']})",
                               "skipped")
                    continue
                vpath = clips[k]
                if rec is None:
                    report.add(vpath, "clip not listed in the annotation file; label from the folder", "assumed")
                scan = scan_or_report(vpath, report)
                if scan is None:
                    continue
                falls = fall_items(items)
                if not is_fall and falls:
                    report.add(csv_path, f"line {rec['line']} ({where}): fall item in an ADL clip; label kept from "
                               "the folder", "assumed")
                meta = {"source": "gmdcsa24", "version": "v2.1" if has_classes else "pre-v2.1",
                        "class_folder": cls, "clip": f"{k:02d}"}
                if rec is not None:
                    meta.update(csv=csv_rel, csv_line=rec["line"], length_s_csv=_length_s(rec["length"]),
                                time_of_recording=rec["time"], attire=rec["attire"],
                                description=rec["description"], classes_raw=rec["classes"], items=items)
                    lcsv = _length_s(rec["length"])
                    ends = [iv[1] for it in items for iv in it["intervals"]]
                    typo = bool(ends and lcsv is not None and lcsv > 3 * max(ends) + 1)
                    if lcsv is not None and abs(lcsv - scan.duration_s) > 2.0 and not typo:
                        report.add(csv_path, f"line {rec['line']} ({where}): Length {rec['length']!r} s disagrees with "
                                   f"the decoded duration {scan.duration_s:.2f} s; using the decoded one", "assumed")
                fall_start = fall_end = None
                if is_fall:
                    ivs = [iv for it in falls for iv in it["intervals"]]
                    if ivs:
                        a = min(iv[0] for iv in ivs)
                        b = max(iv[1] for iv in ivs)
                        if a >= scan.duration_s:
                            report.add(csv_path, f"line {rec['line']} ({where}): fall onset {a:g} s after the clip end "
                                       f"{scan.duration_s:.2f} s; interval unknown", "assumed")
                        else:
                            lcsv = _length_s(rec["length"]) if rec is not None else None
                            to_end = bool(b >= scan.duration_s - 0.6 or (lcsv is not None and b >= lcsv))
                            fall_start = scan.frame_at(a)
                            # an item that runs to the clip's (approximate) Length means "until the end"
                            fall_end = scan.n_frames if to_end else max(fall_start + 1, scan.frame_at(b))
                            meta.update(fall_start_s=a, fall_end_s=b, fall_end_is_clip_end=to_end,
                                        fall_directions=[it["direction"] for it in falls if it["direction"]])
                    elif rec is not None and rec["classes"] is not None:
                        report.add(csv_path, f"line {rec['line']} ({where}): fall clip without a Falling interval; "
                                   "fall interval unknown", "assumed")
                rows.append(video_row(traj_id=f"{DATASET}-Subject_{num}-{cls}-{k:02d}", dataset=DATASET,
                                      subject=subject, video=rel_posix(vpath, root), scan=scan, fall=is_fall,
                                      fall_start=fall_start, fall_end=fall_end, meta=meta))
    return index_frame(rows, timestamps), report.frame()


def annotation_counts(root) -> pd.DataFrame:
    """Clips listed in the annotation CSVs per subject and class (what the paper's Table 1 counts)."""
    root = check_root(root, DATASET)
    report = Report(DATASET, root)
    out = []
    for num, _kind, sdir in find_subjects(root):
        for cls in _CLASSES:
            csv_path = _find_child(sdir, f"{cls}.csv", is_dir=False)
            recs = read_csv_rows(csv_path, report)[0] if csv_path is not None else []
            out.append({"subject": f"S{num}", "class": cls, "listed": len(recs)})
    return pd.DataFrame(out)
