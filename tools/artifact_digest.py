"""Digest every stage output under an artifacts folder, to show that a change left the outputs unchanged.

One line per file: its sha256 and its path (stage folder keys included, so the keys must match too).
Binary and CSV files are hashed as they are; JSON files are hashed after dropping the keys that record
wall-clock time or the git commit (``VOLATILE``), which differ between any two runs. ``timing.csv`` (wall
clock per trajectory) is left out.

    python tools/artifact_digest.py ARTIFACTS_DIR > digest.txt
    diff digest_before.txt digest_after.txt && echo identical
"""
from __future__ import annotations

import argparse
import hashlib
import json
from pathlib import Path

VOLATILE = frozenset({"timing", "cpu_s", "sim_wall_s", "wall_s", "wall_seconds", "git_commit"})
SKIP = frozenset({"timing.csv"})
SUFFIXES = (".npz", ".npy", ".mp4", ".csv", ".json")


def _drop_volatile(obj):
    if isinstance(obj, dict):
        return {k: _drop_volatile(v) for k, v in obj.items() if k not in VOLATILE}
    if isinstance(obj, list):
        return [_drop_volatile(v) for v in obj]
    return obj


def digest(path: Path) -> str:
    """sha256 of a file; for JSON, of its canonical form without :data:`VOLATILE` keys."""
    if path.suffix == ".json":
        blob = json.dumps(_drop_volatile(json.loads(path.read_text())), sort_keys=True).encode()
    else:
        blob = path.read_bytes()
    return hashlib.sha256(blob).hexdigest()


def digests(root: Path) -> dict[str, str]:
    """``{path relative to root: digest}`` of every stage output file under ``root``."""
    return {p.relative_to(root).as_posix(): digest(p) for p in sorted(root.rglob("*"))
            if p.is_file() and p.suffix in SUFFIXES and p.name not in SKIP}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("root", type=Path, help="an artifacts folder (PHARL_ARTIFACTS of a run)")
    for rel, h in digests(ap.parse_args().root).items():
        print(f"{h}  {rel}")


if __name__ == "__main__":
    main()
