"""Jobs for the local-pool tests of tests/test_executors.py, in a module of their own so that the spawned
pool workers import only this (not the test module and everything it imports)."""
import os
from pathlib import Path


def die_once(marker):
    """Kills its worker process the first time it runs for a path named ``b``; then returns the name."""
    marker = Path(marker)
    if marker.name == "b" and not marker.exists():
        marker.write_text("x")
        os._exit(1)
    return marker.name
