"""PHARL: physically aligned representations for fall risk analysis (reference implementation).

Where each part of the paper lives (docs/architecture.md has the table and the import graph):
  simfall/     §4.1 SimFall, the built-in synthetic benchmark: scenes, scenarios, fall dynamics, the generator
  data/        §4.1 datasets: real-dataset readers, the unified index, splits, windows, person crops, clip cache
  motion.py    §3.4 the 3D motion contract, its input checks and the estimator-noise model (docs/design.md §6)
  pose/        §3.4 3D motion from real videos: BlazePose, world grounding, skeleton adapters, the pose stage
  physics/     §3.4 outcome extraction: humanoid, retargeting, simulation, contact descriptors, window labels
  learning/    §3.3, §4.3-4.4 objectives, encoder, views, memory bank, sampler, method table, baselines, trainer
  evaluation/  §4.2, §4.6 metrics, probes, bootstrap, tables and figures
  pipeline/    §3.5 the stages chained and cached: data stages, evaluation world, training runs
  studies/     §4.4 the studies that chose the cpu profile's settings
  config/      §4.4 the profiles smoke / cpu / paper and their sections
  __main__.py  the command line (python -m pharl_lib STAGE); embed.py its embed command for any video
and the shared helpers paths, seeding, keys, outcomes, errors, guards, video, executors, provenance.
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
