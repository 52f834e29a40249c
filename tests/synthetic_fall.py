"""The physics tests' test motion, kept in the library (:mod:`pharl_lib.physics.synthetic_fall`) so the
labelling benchmarks can use it too."""
from pharl_lib.physics.synthetic_fall import synthetic_fall  # noqa: F401
