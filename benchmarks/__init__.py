"""Speed measurements of the library (benchmarks/README.md); each runs as ``python -m benchmarks.NAME``."""
