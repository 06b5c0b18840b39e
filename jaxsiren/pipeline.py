"""The paper end to end: each study as a function from a configuration to a result.

This is the only module that reaches across the whole stack.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array

from jaxsiren.cosmology import FlatLambdaCDM, luminosity_distance
from jaxsiren.detectors import et_triangle
from jaxsiren.fisher import fisher_matrix
from jaxsiren.network import network
from jaxsiren.priors import FaceOnPrior, distance_error
from jaxsiren.waveform import SourceParams

# GW170817-like masses of the paper's Fig. sigma_vs_v: source-frame chirp mass 1.188 Msun,
# m2/m1 = 0.85 (so eta = q/(1+q)^2).
GW170817_MC = 1.188
GW170817_Q = 0.85


class SigmaVsV(eqx.Module):
    """Result of `sigma_vs_v_study`."""

    v: Array
    z: Array
    sigma_v: Array
    rel_error: Array
    """Mean over (theta, phi, psi) of sigma_dL/d_L, shape (n_z, n_sigma_v, n_v)."""
    detector: str = eqx.field(static=True)


def sigma_vs_v_study(
    z=(0.5, 1.0, 2.0, 5.0),
    sigma_v=(0.05, 0.003),
    v=None,
    n_angles: int = 1024,
    seed: int = 0,
    method: str = "gaussian",
    cosmo=None,
) -> SigmaVsV:
    """Paper Fig. sigma_vs_v: d_L error against v for one stationary ET-D interferometer.

    GW170817-like masses at each z, the (d_L, v) Fisher matrix from jacfwd with the
    Earth held still, the face-on prior of each sigma_v, averaged over `n_angles`
    isotropic sky positions and polarizations. `method` is passed to `distance_error`
    ("gaussian": Fisher plus prior, the paper's regime for this figure).
    """
    cosmo = cosmo if cosmo is not None else FlatLambdaCDM(H0=67.8, Om=0.308)
    v = jnp.linspace(0.75, 1.0, 26) if v is None else jnp.asarray(v)
    z = jnp.asarray(z, dtype=float)
    key_t, key_p, key_s = jax.random.split(jax.random.key(seed), 3)
    theta = jnp.arccos(jax.random.uniform(key_t, (n_angles,), minval=-1.0, maxval=1.0))
    phi = jax.random.uniform(key_p, (n_angles,), maxval=2 * jnp.pi)
    psi = jax.random.uniform(key_s, (n_angles,), maxval=jnp.pi)
    eta = GW170817_Q / (1 + GW170817_Q) ** 2
    det = et_triangle()[0]
    net = network((det,))
    out = np.zeros((z.size, len(sigma_v), v.size))
    for i, zi in enumerate(z):
        shape = (v.size, n_angles)
        ev = SourceParams(
            mc=jnp.full(shape, GW170817_MC * (1 + zi)),
            eta=jnp.full(shape, eta),
            dl=jnp.full(shape, luminosity_distance(cosmo, zi)),
            theta=jnp.broadcast_to(theta, shape),
            phi=jnp.broadcast_to(phi, shape),
            psi=jnp.broadcast_to(psi, shape),
            v=jnp.broadcast_to(v[:, None], shape),
        )
        fim = fisher_matrix(ev, net, earth_rotation=False)
        for j, s in enumerate(sigma_v):
            err = distance_error(fim, ev.dl, ev.v, FaceOnPrior(s), method=method)
            out[i, j] = np.asarray(jnp.mean(err.sigma / ev.dl, axis=-1))
    return SigmaVsV(v=v, z=z, sigma_v=jnp.asarray(sigma_v), rel_error=jnp.asarray(out), detector=det.name)
