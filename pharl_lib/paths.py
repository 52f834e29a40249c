"""Where things are written: the artifacts root, stage folders, figures; atomic writes.

``PHARL_ARTIFACTS`` overrides the artifacts root (default ``<repo>/artifacts``) and ``PHARL_FIGURES``
the figures folder (default ``<repo>/figures``; ``make test`` points it into artifacts so the smoke run
never overwrites the committed figures).
"""
from __future__ import annotations

import json
import os
import tempfile
from contextlib import contextmanager
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent


def artifacts_root() -> Path:
    return Path(os.environ.get("PHARL_ARTIFACTS", REPO / "artifacts"))


def figures_dir() -> Path:
    p = Path(os.environ.get("PHARL_FIGURES", REPO / "figures"))
    p.mkdir(parents=True, exist_ok=True)
    return p


def stage_dir(stage: str, key: str) -> Path:
    """Folder of one stage's output, keyed by the hash of what it read (``artifacts/<stage>/<key>``)."""
    p = artifacts_root() / stage / key
    p.mkdir(parents=True, exist_ok=True)
    return p


def relpath(path: Path | str) -> str:
    """Path relative to the repository when inside it (outputs carry no absolute paths)."""
    p = Path(path).resolve()
    try:
        return str(p.relative_to(REPO))
    except ValueError:
        return p.name


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_UMASK = _umask()


def _fsync(path: Path | str) -> None:
    """Flush ``path``'s data to disk (a no-op for a path the block did not create as a file)."""
    if os.path.isfile(path):
        fd = os.open(path, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


@contextmanager
def atomic_path(path: Path | str):
    """Yield a temporary path beside ``path``; rename it onto ``path`` only if the block succeeds.

    The temporary file is flushed to disk (``fsync``) before the rename: without it a machine that stops
    right after the rename can leave ``path`` empty (the rename reached the disk, the data did not), and
    an empty cache file would be read back as a finished result."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=path.suffix + ".tmp", dir=path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        os.chmod(tmp, 0o666 & ~_UMASK)   # mkstemp makes 0600; give the file the mode a plain open() would
        _fsync(tmp)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


def write_json(path: Path | str, obj) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(obj, indent=1, sort_keys=True, default=_json_default))


def read_json(path: Path | str):
    return json.loads(Path(path).read_text())


def write_npz(path: Path | str, **arrays) -> None:
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, **arrays)


def write_csv(path: Path | str, df) -> None:
    with atomic_path(path) as tmp:
        df.to_csv(tmp, index=False)


def _json_default(o):
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o)}")
