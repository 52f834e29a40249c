"""Float32 round-off of the test encoders, the bound the tests' tolerances on float results derive from.

A float32 dot product of K terms rounds by at most K * U32 relative to the sum of its terms' magnitudes,
and by about sqrt(K) * U32 when the roundings fall at random (the usual model for a sum that a kernel's
blocking reorders); through ``depth`` such layers the errors add. The tests that cannot hold bit for bit
across CPUs (another batch shape, another rank split, other kernels) hold to a multiple of
:func:`encoder_rho`; the differences they measured lie 10-200x below it."""
U32 = 2.0 ** -24   # float32 unit round-off (half the spacing of floats near 1)


def encoder_rho(depth: int = 20, k_max: int = 9 * 32) -> float:
    """Relative round-off of the encoder's unit embeddings: ``depth`` layers (the test encoders, width_mult
    1/16: 17 convolutions, the head's 2 linear layers, the normalisation) of dot products of at most
    ``k_max`` terms (a 3x3 convolution over 32 channels). 2.0e-5 at the defaults."""
    return depth * k_max ** 0.5 * U32
