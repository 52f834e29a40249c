"""What every results file records: the config, its hash, the git commit, the package versions."""
from __future__ import annotations

import subprocess
from importlib import metadata

from .config import Config
from .paths import REPO

_PACKAGES = ("torch", "mujoco", "numpy", "scipy", "scikit-learn", "opencv-python-headless", "pandas")


def git_commit() -> str:
    try:
        out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=REPO, capture_output=True,
                             text=True, timeout=5)
        return out.stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def package_versions() -> dict:
    out = {}
    for p in _PACKAGES:
        try:
            out[p] = metadata.version(p)
        except metadata.PackageNotFoundError:
            out[p] = None
    return out


def provenance(cfg: Config, sections: tuple[str, ...] = ()) -> dict:
    """A dict to embed in a results JSON."""
    secs = sections or tuple(k for k in cfg.to_dict() if k != "profile")
    return {"profile": cfg.profile, "config": cfg.to_dict(), "config_hash": cfg.section_hash(*secs),
            "git_commit": git_commit(), "packages": package_versions()}


def run_note(cfg: Config) -> str:
    """The line a notebook's first output cell shows: profile, datasets, commit, date."""
    import datetime as _dt

    note = (f"profile {cfg.profile} · datasets {','.join(cfg.data.datasets)} · commit {git_commit()} · "
            f"run {_dt.datetime.now(_dt.timezone.utc).strftime('%Y-%m-%d %H:%M UTC')}")
    print(note)
    return note
