"""Fixed-node quadrature rules (jit-, vmap- and grad-safe): Gauss-Legendre on [a, b]."""

import functools

import jax.numpy as jnp
import numpy as np


@functools.cache
def _leggauss(n: int) -> tuple[np.ndarray, np.ndarray]:
    return np.polynomial.legendre.leggauss(n)


@functools.cache
def isotropic_inclination_rule(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Nodes iota [rad] on [0, pi/2] (n, uniform) and trapezoid weights times sin(iota): the
    rule for int_0^{pi/2} sin(iota) f(iota) d(iota), the isotropic average of f (face-off
    folded onto face-on; the weights sum to 1 up to the rule's O(h^2) error)."""
    iota = np.linspace(0.0, np.pi / 2, n)
    trap = np.full(n, iota[1] - iota[0])
    trap[[0, -1]] *= 0.5
    return iota, trap * np.sin(iota)


def gauss_legendre(a, b, n: int):
    """Nodes and weights of the n-point Gauss-Legendre rule mapped onto [a, b].

    `a`, `b` may be arrays (broadcast together); the node axis is appended last.
    """
    x, w = _leggauss(n)
    a = jnp.asarray(a)[..., None]
    b = jnp.asarray(b)[..., None]
    half = 0.5 * (b - a)
    return a + half * (x + 1.0), half * w
