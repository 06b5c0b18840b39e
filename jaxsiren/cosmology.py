r"""Homogeneous flat cosmologies: expansion rate, distances, volume and cosmic time.

A cosmology is an equinox Module (a pytree) whose only model-specific method is the
dimensionless expansion rate $E(z) = H(z)/H_0$; every function here is written against
that method, so adding a model (as `FlatW0WaCDM` does) touches no caller. Functions take
the cosmology first, so ``jax.grad(f)(cosmo, z)`` returns a cosmology of gradients.

Units: H0 and H(z) in km/s/Mpc, distances in Mpc, volumes in Mpc^3, times in Gyr.
Radiation is neglected (as in the paper, Eq. dl_lcdm).

The distance and time functions are jitted: called eagerly (a user's first d_L), each is
one small compiled program per input shape, not one per array operation; inside a
caller's trace they inline as usual. The cosmology is a pytree argument, so a new H0 or
Om is a new input, not a new program.
"""

import abc

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from jaxsiren._checks import check_range
from jaxsiren._quadrature import gauss_legendre
from jaxsiren.constants import C_KM_S, HUBBLE_TIME_GYR_KM_S_MPC

# Gauss-Legendre nodes for the line-of-sight integrals, taken in u = ln(1+z) where the
# integrand is smooth up to z = 20. 32 nodes give <= 1e-13 relative error against
# scipy.integrate.quad on z in [1e-4, 20] (tests/test_cosmology.py).
N_NODES = 32


class Cosmology(eqx.Module):
    """A flat homogeneous cosmology. Subclasses define `efunc`; fields are floats/arrays."""

    H0: Float[ArrayLike, ""]
    """Hubble constant [km/s/Mpc]."""
    Om: Float[ArrayLike, ""]
    """Matter density today (flat: Omega_DE = 1 - Om)."""

    @abc.abstractmethod
    def efunc(self, z: Float[ArrayLike, "*z"]) -> Float[Array, "*z"]:
        """Dimensionless expansion rate E(z) = H(z)/H0."""

    def validate(self) -> None:
        """Raise ValueError for parameters outside the physical range (concrete values)."""
        check_range("H0 [km/s/Mpc]", self.H0, 0.0, jnp.inf, lo_open=True, hi_open=True)
        check_range("Om", self.Om, 0.0, 1.0, lo_open=True)


class FlatLambdaCDM(Cosmology):
    r"""Flat Lambda-CDM: $E(z) = \sqrt{\Omega_m (1+z)^3 + 1 - \Omega_m}$ (paper Eq. dl_lcdm)."""

    def efunc(self, z):
        z = jnp.asarray(z)
        return jnp.sqrt(self.Om * (1.0 + z) ** 3 + 1.0 - self.Om)


class FlatW0WaCDM(Cosmology):
    r"""Flat CPL dark energy $w(a) = w_0 + w_a (1 - a)$ (Chevallier & Polarski 2001; Linder 2003).

    $\rho_{DE}(z)/\rho_{DE,0} = (1+z)^{3(1+w_0+w_a)} \exp[-3 w_a z/(1+z)]$.
    """

    w0: Float[ArrayLike, ""] = -1.0
    wa: Float[ArrayLike, ""] = 0.0

    def efunc(self, z):
        z = jnp.asarray(z)
        de = (1.0 + z) ** (3.0 * (1.0 + self.w0 + self.wa)) * jnp.exp(-3.0 * self.wa * z / (1.0 + z))
        return jnp.sqrt(self.Om * (1.0 + z) ** 3 + (1.0 - self.Om) * de)


def hubble_distance(cosmo: Cosmology) -> Float[Array, ""]:
    """c/H0 in Mpc."""
    return C_KM_S / jnp.asarray(cosmo.H0)


def hubble_time(cosmo: Cosmology) -> Float[Array, ""]:
    """1/H0 in Gyr (the paper's t_H, the upper end of the delay-time distribution)."""
    return HUBBLE_TIME_GYR_KM_S_MPC / jnp.asarray(cosmo.H0)


@jax.jit
def hubble_parameter(cosmo: Cosmology, z: Float[ArrayLike, "*z"]) -> Float[Array, "*z"]:
    """H(z) = H0 E(z) in km/s/Mpc."""
    return cosmo.H0 * cosmo.efunc(z)


def _integrate_ln1pz(integrand, z):
    """∫_0^{ln(1+z)} integrand(u) du by Gauss-Legendre, for any shape of z."""
    u, w = gauss_legendre(0.0, jnp.log1p(jnp.asarray(z)), N_NODES)
    return jnp.sum(w * integrand(u), axis=-1)


@jax.jit
def comoving_distance(cosmo: Cosmology, z: Float[ArrayLike, "*z"]) -> Float[Array, "*z"]:
    r"""Line-of-sight comoving distance $D_C = (c/H_0)\int_0^z dz'/E(z')$ in Mpc (Hogg 1999, eq. 15)."""
    chi = _integrate_ln1pz(lambda u: jnp.exp(u) / cosmo.efunc(jnp.expm1(u)), z)
    return hubble_distance(cosmo) * chi


@jax.jit
def luminosity_distance(cosmo: Cosmology, z: Float[ArrayLike, "*z"]) -> Float[Array, "*z"]:
    r"""Luminosity distance $d_L = (1+z) D_C$ in Mpc (Hogg 1999, eq. 21; flat)."""
    return (1.0 + jnp.asarray(z)) * comoving_distance(cosmo, z)


@jax.jit
def differential_comoving_volume(cosmo: Cosmology, z: Float[ArrayLike, "*z"]) -> Float[Array, "*z"]:
    r"""Full-sky $dV_C/dz = 4\pi (c/H_0) D_C^2 / E(z)$ in Mpc^3 (Hogg 1999, eq. 28 times 4 pi)."""
    return 4.0 * jnp.pi * hubble_distance(cosmo) * comoving_distance(cosmo, z) ** 2 / cosmo.efunc(z)


@jax.jit
def lookback_time(cosmo: Cosmology, z: Float[ArrayLike, "*z"]) -> Float[Array, "*z"]:
    r"""Lookback time $t_L = t_H \int_0^z dz'/[(1+z')E(z')]$ in Gyr (Hogg 1999, eq. 30)."""
    return hubble_time(cosmo) * _integrate_ln1pz(lambda u: 1.0 / cosmo.efunc(jnp.expm1(u)), z)


def _time_integrand(cosmo, x):
    # With x = a^(3/2), dt = (2/3) t_H dx / (x E); x E -> sqrt(Om) as x -> 0 (matter era),
    # so the integrand is smooth on [0, x] and Gauss-Legendre converges fast.
    return (2.0 / 3.0) / (x * cosmo.efunc(x ** (-2.0 / 3.0) - 1.0))


@jax.jit
def cosmic_time(cosmo: Cosmology, z: Float[ArrayLike, "*z"]) -> Float[Array, "*z"]:
    r"""Age of the Universe at z, $t(z) = t_H \int_z^\infty dz'/[(1+z')E(z')]$, in Gyr."""
    x_end = (1.0 + jnp.asarray(z)) ** -1.5
    x, w = gauss_legendre(0.0, x_end, N_NODES)
    return hubble_time(cosmo) * jnp.sum(w * _time_integrand(cosmo, x), axis=-1)


def age(cosmo: Cosmology) -> Float[Array, ""]:
    """Age of the Universe today in Gyr."""
    return cosmic_time(cosmo, 0.0)


def redshift_at_time(cosmo: Cosmology, t_gyr: Float[ArrayLike, "*t"]) -> Float[Array, "*t"]:
    """Inverse of `cosmic_time`: the redshift at which the Universe is `t_gyr` Gyr old.

    Newton iteration (optimistix) on x = (1+z)^(-3/2), started from the exact flat
    Lambda-CDM inverse (so one step suffices there), differentiable by the implicit
    function theorem. `t_gyr` must be positive; values above the age give z < 0.
    """
    import optimistix as optx  # here, not at import: 0.12 s of `import jaxsiren`

    check_range("t_gyr [Gyr]", t_gyr, 0.0, jnp.inf, lo_open=True, hi_open=True)
    t = jnp.asarray(t_gyr, dtype=jnp.result_type(float))
    th = hubble_time(cosmo)
    ol = 1.0 - cosmo.Om
    # Flat LCDM: t = (2/3) t_H / sqrt(OL) asinh(sqrt(OL/Om) x).
    x0 = jnp.sqrt(cosmo.Om / ol) * jnp.sinh(1.5 * jnp.sqrt(ol) * t / th)

    def solve_one(t1, x1):
        def residual(x, _):
            xi, wi = gauss_legendre(0.0, x, N_NODES)
            return th * jnp.sum(wi * _time_integrand(cosmo, xi)) / t1 - 1.0

        sol = optx.root_find(residual, optx.Newton(rtol=1e-13, atol=1e-13), x1, throw=False)
        return sol.value

    flat_t, flat_x0 = jnp.ravel(t), jnp.ravel(jnp.broadcast_to(x0, t.shape))
    x = jax.vmap(solve_one)(flat_t, flat_x0).reshape(t.shape)
    return x ** (-2.0 / 3.0) - 1.0
