"""A reproducible BNS batch for the benchmarks (the paper's population, roughly)."""

import jax.numpy as jnp
import numpy as np

import jaxsiren as js


def bns_batch(n: int, seed: int = 0) -> js.SourceParams:
    rng = np.random.default_rng(seed)
    cosmo = js.FlatLambdaCDM(H0=67.8, Om=0.308)
    z = rng.uniform(0.05, 4.0, n)
    m1, m2 = rng.normal(1.33, 0.09, n), rng.normal(1.33, 0.09, n)
    mt = m1 + m2
    eta = m1 * m2 / mt**2
    return js.SourceParams(
        mc=jnp.asarray(mt * eta**0.6 * (1 + z)),
        eta=jnp.asarray(eta),
        dl=js.luminosity_distance(cosmo, z),
        theta=jnp.asarray(np.arccos(rng.uniform(-1, 1, n))),
        phi=jnp.asarray(rng.uniform(0, 2 * np.pi, n)),
        psi=jnp.asarray(rng.uniform(0, np.pi, n)),
        v=jnp.asarray(1 - np.abs(rng.normal(0, 0.05, n))),
        tc=jnp.asarray(rng.uniform(0, js.constants.SIDEREAL_DAY_S, n)),
        phic=jnp.asarray(rng.uniform(0, 2 * np.pi, n)),
    )
