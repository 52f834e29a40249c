"""The scenario backend the SimFall generator drives by default.

:func:`pharl_lib.simfall.generate.generate_simfall` takes a *backend*: a module (or, for one worker, an
object) with ``sample_scenario``, ``simulate`` and ``SimulationUnstable``. This module is SimFall's own:
sampling from :mod:`.scenarios`, simulation from :mod:`.episode`. Tests pass a stand-in instead.
"""
from .scenarios import sample_scenario
from .episode import SimulationUnstable, simulate

__all__ = ["sample_scenario", "simulate", "SimulationUnstable"]
