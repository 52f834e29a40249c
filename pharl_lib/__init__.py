"""PHARL: physically aligned representations for fall risk analysis (reference implementation).

Where each part of the paper lives:
  data/        §4.1 datasets: SimFall generator, real-dataset readers, splits, windows, clip cache
  physics/     §3.4 outcome extraction: humanoid, retargeting, simulation, contact descriptors, window labels
  motion.py    3D motion contract and skeleton adapters (docs/design.md §6)
  learning/    §3.3 objectives, encoder, views, memory bank, sampler, trainer
  evaluation/  §4.2 metrics, §4.6 representation analysis, tables and figures
"""
import os as _os
import warnings as _warnings

# Headless rendering: set once, before anything imports mujoco.
_os.environ.setdefault("MUJOCO_GL", "egl")
_os.environ.setdefault("PYOPENGL_PLATFORM", _os.environ["MUJOCO_GL"])
# OpenMP threads that spin while waiting stall torch ~8x when another process shares the 2 cores
# (measured: 2.9 s vs 0.39 s per forward+backward); passive waiting costs nothing when idle.
_os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

# tqdm.auto inside a kernel without ipywidgets: fall back to text bars quietly.
_warnings.filterwarnings("ignore", message="IProgress not found")

from .config import Config, ConfigError, load_config  # noqa: E402

__all__ = ["Config", "ConfigError", "load_config"]
