"""Fixed-node quadrature rules (jit-, vmap- and grad-safe): Gauss-Legendre on [a, b]."""

import functools

import jax.numpy as jnp
import numpy as np


@functools.cache
def _leggauss(n: int) -> tuple[np.ndarray, np.ndarray]:
    return np.polynomial.legendre.leggauss(n)


def gauss_legendre(a, b, n: int):
    """Nodes and weights of the n-point Gauss-Legendre rule mapped onto [a, b].

    `a`, `b` may be arrays (broadcast together); the node axis is appended last.
    """
    x, w = _leggauss(n)
    a = jnp.asarray(a)[..., None]
    b = jnp.asarray(b)[..., None]
    half = 0.5 * (b - a)
    return a + half * (x + 1.0), half * w
