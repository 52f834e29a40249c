"""Studies that choose the artifact's settings by measurement (their tables feed the notebooks)."""
