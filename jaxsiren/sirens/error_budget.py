r"""The distance error budget of a bright siren beyond its GW measurement.

A siren's redshift comes from its host and its distance from the GW strain. Three terms join
the instrumental error $\sigma_{inst}$ in quadrature (each a pure function of one event,
batched by broadcasting):

* weak lensing, $\sigma_{lens} = (1 - f_{delens})\, 0.066\,[(1 - (1+z)^{-1/4})/0.25]^{1.8}
  d_L$: the fit of Hirata, Holz & Cutler 2010 (PRD 81, 124046) as written by Tamanini et
  al. 2016 (JCAP 04, 002; the paper's Eq. for sigma_lens, Sec. 3.2), reduced by a delensing fraction
  $f_{delens}$ of the lensing scatter removed with foreground mass maps (Speri et al. 2021,
  PRD 103, 083526, find tens of percent possible at high z; 0 is the paper's budget);
* the host's peculiar velocity $v_p$ along the line of sight (`peculiar_velocity_error`);
* the error of the host redshift itself, spectroscopic $\sigma_z$ or photometric
  $\sigma_{z0}(1+z)$, propagated through $d_L(z)$ of the fiducial cosmology
  (`redshift_error`).

`ErrorBudget` holds the knobs as pytree leaves, so ``jax.grad`` of a forecast reaches them;
its default is the paper's budget (lensing alone).
"""

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from jaxsiren._checks import check_range
from jaxsiren.constants import C_KM_S
from jaxsiren.cosmology import Cosmology, hubble_parameter, luminosity_distance

PECULIAR_VELOCITY_FORMS = ("hui-greene", "kocsis")
"""The two published forms of the peculiar-velocity term (`peculiar_velocity_error`)."""


@jax.jit
def sigma_dl_0(dl: Float[ArrayLike, "*n"], snr: Float[ArrayLike, "*n"]) -> Float[Array, "*n"]:
    """The "widely adopted" error 2 d_L/rho [Mpc] (paper Sec. 2.2)."""
    return 2.0 * jnp.asarray(dl) / jnp.asarray(snr)


@jax.jit
def lensing_error(
    z: Float[ArrayLike, "*n"], dl: Float[ArrayLike, "*n"], delensing: Float[ArrayLike, ""] = 0.0
) -> Float[Array, "*n"]:
    r"""Weak-lensing error $(1 - f)\,0.066\,[(1 - (1+z)^{-1/4})/0.25]^{1.8} d_L$ [Mpc].

    The fit of Hirata, Holz & Cutler 2010 as used by Tamanini et al. 2016 (paper Sec. 3.2),
    with a fraction `delensing` = f in [0, 1] of it removed (0: the paper's).
    """
    z = jnp.asarray(z)
    fit = 0.066 * ((1.0 - (1.0 + z) ** -0.25) / 0.25) ** 1.8 * jnp.asarray(dl)
    return (1.0 - jnp.asarray(delensing)) * fit


def peculiar_velocity_error(
    z: Float[ArrayLike, "*n"],
    dl: Float[ArrayLike, "*n"],
    hubble: Float[ArrayLike, "*n"],
    v_pec_km_s: Float[ArrayLike, ""],
    form: str = "hui-greene",
) -> Float[Array, "*n"]:
    r"""d_L error [Mpc] from a host peculiar velocity of rms `v_pec_km_s` along the line of sight.

    `hubble` is H(z) [km/s/Mpc] of the fiducial cosmology at the event's redshift z and
    `dl` its distance [Mpc]. Derivation, to first order in $v/c$: the host's observed
    redshift is $1 + z = (1 + \bar z)(1 + v/c)$, and the GW luminosity distance, like the
    light's, is $d_L = (1+z)^2 d_A$ with $d_A$ set by the observer's ray bundle, so
    $d_L = \bar d_L(\bar z)(1 + 2v/c)$. Read at the observed z,
    $\bar d_L(\bar z) = \bar d_L(z) - \bar d_L'(z)(1+z)v/c$ with
    $\bar d_L' = d_L/(1+z) + (1+z)c/H$, hence

    $\delta d_L/d_L = [1 - (1+z)^2 c/(H d_L)]\, v/c$,

    the source-velocity term of Hui & Greene 2006 (PRD 73, 123526), form
    "hui-greene" (the default). Kocsis, Frei, Haiman & Menou 2006 (ApJ 637, 27) and
    Tamanini et al. 2016 (JCAP 04, 002) write $[1 + c(1+z)/(H d_L)]\, v/c$,
    form "kocsis": one power of (1+z) less in the second term and the opposite sign of
    the first. At low z both tend to $v/(cz)$, the Hubble-flow limit, and both tend to
    $v/c$ at high z; in between they differ by 10% at z = 0.1 and by a factor 3.7 at z = 1
    (0.08% against 0.29% of d_L for v_p = 500 km/s, both far below lensing's 2.9%).
    """
    if form not in PECULIAR_VELOCITY_FORMS:
        raise ValueError(f"form must be one of {PECULIAR_VELOCITY_FORMS}, got {form!r}")
    z, dl, hubble = jnp.asarray(z), jnp.asarray(dl), jnp.asarray(hubble)
    # d_L times the bracket, so that d_L = 0 (z = 0) gives c/H0 v/c, not 0 * inf.
    if form == "hui-greene":
        scaled = dl - (1.0 + z) ** 2 * C_KM_S / hubble
    else:
        scaled = dl + (1.0 + z) * C_KM_S / hubble
    return jnp.abs(scaled) * jnp.asarray(v_pec_km_s) / C_KM_S


def redshift_error(
    z: Float[ArrayLike, "*n"],
    ddl_dz: Float[ArrayLike, "*n"],
    sigma_z: Float[ArrayLike, ""] = 0.0,
    sigma_z0_phot: Float[ArrayLike, ""] = 0.0,
) -> Float[Array, "*n"]:
    r"""d_L error [Mpc] from the host redshift's own error, $|d d_L/dz|\,\sigma_z(z)$.

    $\sigma_z(z)^2 = \sigma_{z,spec}^2 + [\sigma_{z0}(1+z)]^2$: a spectroscopic error
    `sigma_z` (absolute) and a photometric one `sigma_z0_phot` (1+z) in quadrature; either
    may be 0. `ddl_dz` [Mpc] is the fiducial d d_L/dz at the event (`distance_derivative`).
    Where both are 0 the gradient is 0, not NaN (sqrt's at 0): that is the gradient of
    any sum in quadrature that holds this term, sigma_tot's included.
    """
    z = jnp.asarray(z)
    var_z = jnp.asarray(sigma_z) ** 2 + (jnp.asarray(sigma_z0_phot) * (1.0 + z)) ** 2
    some = var_z > 0.0
    return jnp.abs(jnp.asarray(ddl_dz)) * jnp.where(some, jnp.sqrt(jnp.where(some, var_z, 1.0)), 0.0)


@jax.jit
def distance_derivative(cosmo: Cosmology, z: Float[ArrayLike, "*n"]) -> Float[Array, "*n"]:
    """d d_L/dz [Mpc] of `cosmo` at each z, by forward-mode autodiff of `luminosity_distance`."""
    z = jnp.asarray(z, dtype=float)
    return jax.jvp(lambda x: luminosity_distance(cosmo, x), (z,), (jnp.ones_like(z),))[1]


class BudgetErrors(eqx.Module):
    """The budget's error terms of each event [Mpc]."""

    lensing: Float[Array, "*n"]
    peculiar_velocity: Float[Array, "*n"]
    redshift: Float[Array, "*n"]


class ErrorBudget(eqx.Module):
    """What besides the GW measurement limits each siren's distance, in quadrature.

    The default is the paper's budget: lensing alone, nothing delensed. `full` is a
    realistic one. The numeric fields are pytree leaves (differentiable); `form` is static.
    """

    v_pec_km_s: Float[ArrayLike, ""] = 0.0
    """Line-of-sight rms peculiar velocity of the hosts [km/s] (0: none)."""
    sigma_z: Float[ArrayLike, ""] = 0.0
    """Spectroscopic host-redshift error (absolute, in z)."""
    sigma_z0_phot: Float[ArrayLike, ""] = 0.0
    """Photometric host-redshift error sigma_z0, scaled as sigma_z0 (1+z)."""
    delensing: Float[ArrayLike, ""] = 0.0
    """Fraction of the lensing error removed, in [0, 1]."""
    form: str = eqx.field(static=True, default="hui-greene")
    """Peculiar-velocity form: "hui-greene" (derived; default) or "kocsis" (`peculiar_velocity_error`)."""

    def __check_init__(self):
        check_range("v_pec_km_s [km/s]", self.v_pec_km_s, 0.0, C_KM_S, hi_open=True)
        check_range("sigma_z", self.sigma_z, 0.0, 1.0)
        check_range("sigma_z0_phot", self.sigma_z0_phot, 0.0, 1.0)
        check_range("delensing", self.delensing, 0.0, 1.0)
        if self.form not in PECULIAR_VELOCITY_FORMS:
            raise ValueError(f"form must be one of {PECULIAR_VELOCITY_FORMS}, got {self.form!r}")

    @classmethod
    def full(cls, v_pec_km_s: float = 500.0, sigma_z: float = 1e-4, **fields) -> "ErrorBudget":
        """A realistic budget: v_p = 500 km/s (the rms of Kocsis et al. 2006 and Tamanini et
        al. 2016), a spectroscopic host redshift to 1e-4 (our assumption: 30 km/s, below the
        peculiar velocity; the term is linear in sigma_z), lensing as in the paper."""
        return cls(v_pec_km_s=v_pec_km_s, sigma_z=sigma_z, **fields)

    def errors_at(self, z, dl, ddl_dz, hubble) -> BudgetErrors:
        """The error terms [Mpc] of events at redshift `z` and distance `dl` [Mpc], given the
        fiducial d d_L/dz [Mpc] and H(z) [km/s/Mpc] there: pure, for jit, vmap and grad."""
        return BudgetErrors(
            lensing=lensing_error(z, dl, self.delensing),
            peculiar_velocity=peculiar_velocity_error(z, dl, hubble, self.v_pec_km_s, self.form),
            redshift=redshift_error(z, ddl_dz, self.sigma_z, self.sigma_z0_phot),
        )

    def errors(self, cosmo: Cosmology, z, dl) -> BudgetErrors:
        """The error terms [Mpc] of events at `z` and `dl` [Mpc] under the fiducial `cosmo`."""
        return self.errors_at(z, dl, distance_derivative(cosmo, z), hubble_parameter(cosmo, z))

    def total_at(self, sigma_inst, z, dl, ddl_dz, hubble) -> Float[Array, "*n"]:
        """sigma_tot [Mpc]: `sigma_inst` [Mpc] and every term of the budget in quadrature."""
        e = self.errors_at(z, dl, ddl_dz, hubble)
        return total_error(sigma_inst, e.lensing, e.peculiar_velocity, e.redshift)


@jax.jit
def total_error(*errors: Float[ArrayLike, "*n"]) -> Float[Array, "*n"]:
    """Errors added in quadrature [Mpc] (paper Eq. for sigma_tot)."""
    return jnp.sqrt(sum(jnp.asarray(e) ** 2 for e in errors))


__all__ = [
    "PECULIAR_VELOCITY_FORMS",
    "BudgetErrors",
    "ErrorBudget",
    "distance_derivative",
    "lensing_error",
    "peculiar_velocity_error",
    "redshift_error",
    "sigma_dl_0",
    "total_error",
]
