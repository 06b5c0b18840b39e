r"""The short GRBs an instrument sees per year from a BNS population: the sky it observes,
whether or not a GW detector is running.

A burst at redshift z seen at viewing angle theta_v triggers the instrument with probability
$P(z, \theta_v)$ (`counterpart.detection_probability`). Over an isotropic population with
the local merger rate R0 [Gpc^-3 yr^-1] the bursts per observer-frame year are

$N = \epsilon\, R_0 \int_0^{z_{max}} \frac{R_m(z)}{R_m(0)} \frac{dV_C/dz}{1+z}
     \int_0^{\pi/2} \sin\theta_v\, P(z, \theta_v)\, d\theta_v\, dz$

with $\epsilon$ the instrument's sky fraction times duty cycle. It is a deterministic
quadrature (no sources are drawn), smooth in the jet's parameters, R0 and the cosmology, so
the calibration on the observed burst rates (`jaxsiren.analysis.calibration`) differentiates it.

Quadrature: Gauss-Legendre in ln z on (Z_MIN, z_max) and the trapezoid rule on a uniform
theta_v grid. A one-luminosity jet's P falls from 1 to 0 over Delta theta ~ tau theta_c^2 /
theta_v (0.1 deg for a 4.7 deg Gaussian core at 20 deg), narrower than any affordable grid:
the trapezoid's error there has either sign and averages out over z. `tests/test_grb_sky.py`
holds the defaults against grids four times denser.
"""

import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from jaxsiren._chunks import as_traced
from jaxsiren._compile import jit
from jaxsiren._quadrature import gauss_legendre, isotropic_inclination_rule
from jaxsiren.cosmology import Cosmology, luminosity_distance
from jaxsiren.sirens.counterpart import DEFAULT_FLUX_TAU, Instrument, Jet, detection_probability
from jaxsiren.sirens.host import HostModel, host_odds
from jaxsiren.sirens.population import Population, merger_rate, redshift_density

Z_MIN = 1e-4
"""Lowest redshift integrated (below it the volume, ~z^3, holds < 1e-9 of the bursts)."""
N_Z = 256
N_THETA = 513


def burst_fraction(
    jet: Jet, inst: Instrument, cosmo: Cosmology, z, *, tau=DEFAULT_FLUX_TAU, n_theta: int = N_THETA
) -> Float[Array, "*z"]:
    """Fraction of isotropically oriented bursts at redshift `z` that trigger `inst` (not
    times its sky fraction and duty cycle): the inner integral of the module docstring."""
    z = jnp.asarray(z, dtype=float)
    theta, w = isotropic_inclination_rule(n_theta)
    dl = luminosity_distance(cosmo, z)
    p = detection_probability(jet, inst, z[..., None], dl[..., None], jnp.cos(theta), tau=tau, in_view=False)
    return jnp.sum(w * p, -1)


def grb_sky_rate(
    jet: Jet,
    inst: Instrument,
    cosmo: Cosmology,
    population: Population,
    local_rate: Float[ArrayLike, ""],
    *,
    tau=DEFAULT_FLUX_TAU,
    n_z: int = N_Z,
    n_theta: int = N_THETA,
) -> Float[Array, ""]:
    """Bursts per observer-frame year from BNS mergers that trigger `inst`, in its field of
    view and while it observes (module docstring); R0 `local_rate` [Gpc^-3 yr^-1].

    Differentiable in every leaf of `jet`, `cosmo` and `population` and in R0 and tau.
    """
    args = as_traced((jet, cosmo, population, local_rate, tau))
    return _grb_sky_rate(args[0], inst, *args[1:], int(n_z), int(n_theta))


def _seen_per_ln_z(jet, inst, cosmo, population, tau, n_z, n_theta):
    """(z nodes, weights x bursts seen per unit ln z [Mpc^3, per unit local rate]) on the
    Gauss-Legendre rule in ln z: the integrand of the sky rate, node by node."""
    u, w = gauss_legendre(jnp.log(Z_MIN), jnp.log(population.z_max), n_z)
    z = jnp.exp(u)
    density = redshift_density(cosmo, population, z) / merger_rate(cosmo, population, 0.0)
    seen = burst_fraction(jet, inst, cosmo, z, tau=tau, n_theta=n_theta)
    return z, w * z * density * seen  # dz = z du; density in Mpc^3 per unit z


@jit
def _grb_sky_rate(jet, inst, cosmo, population, local_rate, tau, n_z, n_theta):
    _, seen = _seen_per_ln_z(jet, inst, cosmo, population, tau, n_z, n_theta)
    return inst.efficiency * local_rate * 1e-9 * jnp.sum(seen)  # R0 per Gpc^3


def redshift_fractions(
    jet: Jet,
    inst: Instrument,
    cosmo: Cosmology,
    population: Population,
    host: HostModel,
    *,
    tau=DEFAULT_FLUX_TAU,
    n_z: int = N_Z,
    n_theta: int = N_THETA,
) -> tuple[Float[Array, ""], Float[Array, ""]]:
    """Fractions of the bursts `inst` detects (no GW localisation) that `host` gives a
    redshift of any kind and a spectroscopic one: the model's number for a burst sample
    such as Swift's short GRBs, to hold against the observed (`sirens.host`)."""
    args = as_traced((jet, cosmo, population, host, tau))
    return _redshift_fractions(args[0], inst, *args[1:], int(n_z), int(n_theta))


@jit
def _redshift_fractions(jet, inst, cosmo, population, host, tau, n_z, n_theta):
    z, seen = _seen_per_ln_z(jet, inst, cosmo, population, tau, n_z, n_theta)
    odds = host_odds(host, inst, luminosity_distance(cosmo, z), jnp.inf)
    total = jnp.sum(seen)
    return jnp.sum(seen * odds.redshift) / total, jnp.sum(seen * odds.spectroscopic) / total


__all__ = ["burst_fraction", "grb_sky_rate", "redshift_fractions"]
