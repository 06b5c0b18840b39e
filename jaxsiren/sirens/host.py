r"""Whether a joint GW + GRB event yields its host's redshift, and of which kind.

A burst gives a siren's redshift only once its host galaxy is found, and that needs an
arcsecond position. Two routes lead there (each event takes the better):

* the mission's X-ray telescope finds the afterglow (Swift-XRT, SVOM-MXT, THESEUS-SXI),
  with probability `Instrument.xray_followup` wherever the burst is;
* an optical search finds the kilonova inside the localisation of area $\Omega$, the GW
  $\Omega_{90}$ and the instrument's own combined as two concentric Gaussian regions
  (precisions add: $1/\Omega = 1/\Omega_{GW} + 1/\Omega_{inst}$, which tends to the smaller
  of the two when they differ much). It succeeds with probability
  $[1 + (\Omega/\Omega_s)^k]^{-1}\,\Phi([m_{lim} - M_{KN} - \mu(d_L)]/\sigma_m)$: the sky
  a wide-field telescope tiles, times the kilonova being brighter than its depth.

Given a position, the host is associated with probability `association`, and its
redshift is spectroscopic if the host is brighter than the spectroscopic depth,
photometric if brighter than the photometric one: $\Phi([m_{spec} - M_h - \mu]/\sigma_m)$
and $\Phi([m_{phot} - M_h - \mu]/\sigma_m) - \Phi([m_{spec} - \ldots])$. Distance moduli
$\mu = 5\log_{10}(d_L/10\,pc)$, no K-correction (our simplification).

Every number is a pytree leaf of `HostModel` (differentiable), and each says where it comes
from. The model is held against the Swift sample: the fraction of BAT short bursts it gives
a redshift against the observed (`tests/test_host.py`).
"""

import equinox as eqx
import jax.numpy as jnp
from jax.scipy.special import ndtr
from jaxtyping import Array, ArrayLike, Float

from jaxsiren._checks import check_range, is_concrete
from jaxsiren.sirens.counterpart import Instrument

SWIFT_REDSHIFT_FRACTION = 69 / 150
"""Fraction of Swift short GRBs with a host redshift of either kind: 69 hosts with
redshifts modelled by Nugent et al. 2022 (ApJ 940, 57) out of ~150 Swift short GRBs of
2005-2021 (Fong et al. 2022 hold 90 of them, "~60% of the total")."""


class HostModel(eqx.Module):
    """The host-identification model (module docstring); defaults as each field says."""

    search_area_deg2: Float[ArrayLike, ""] = 10.0
    """Localisation area [deg^2] an optical search covers with probability 1/2: a few
    pointings of a ~10 deg^2 camera (Rubin's 9.6 deg^2, Ivezic et al. 2019, ApJ 873, 111);
    the number of pointings is our assumption."""
    search_slope: Float[ArrayLike, ""] = 2.0
    """Steepness k of the search's fall with area (our assumption)."""
    search_depth_mag: Float[ArrayLike, ""] = 24.0
    """Limiting magnitude of the search: Rubin's single-visit r ~ 24.5 (Ivezic et al. 2019),
    half a magnitude shallower for short target-of-opportunity exposures (our assumption)."""
    kilonova_abs_mag: Float[ArrayLike, ""] = -16.0
    """Peak absolute magnitude of the kilonova: AT2017gfo's M_r ~ -16 (Cowperthwaite et al.
    2017, ApJL 848, L17)."""
    host_abs_mag: Float[ArrayLike, ""] = -20.5
    """Absolute magnitude of a short-GRB host (~L*): our assumption, near the median of the
    hosts of Fong et al. 2022 (ApJ 940, 56)."""
    spec_depth_mag: Float[ArrayLike, ""] = 23.5
    """Faintest host with a spectroscopic redshift (8-m class spectroscopy): our assumption."""
    phot_depth_mag: Float[ArrayLike, ""] = 26.0
    """Faintest host with a photometric redshift: Fong et al. 2022's imaging reaches 24-27 mag."""
    mag_scatter: Float[ArrayLike, ""] = 1.0
    """Scatter [mag] of kilonova and host magnitudes about their means: our assumption."""
    association: Float[ArrayLike, ""] = 0.93
    """Probability that an arcsecond position gives a host: 84 of 90 (Fong et al. 2022)."""
    sigma_z_spec: Float[ArrayLike, ""] = 1e-4
    """Error of a spectroscopic redshift (as `ErrorBudget.full`; our assumption)."""
    sigma_z0_phot: Float[ArrayLike, ""] = 0.03
    """Photometric redshift error sigma_z0 (1 + z): a common assumption (e.g. Ilbert et al. 2009)."""

    def __check_init__(self):
        check_range("search_area_deg2 [deg^2]", self.search_area_deg2, 0.0, 41253.0, lo_open=True)
        check_range("search_slope", self.search_slope, 0.0, 20.0, lo_open=True)
        for name in ("search_depth_mag", "spec_depth_mag", "phot_depth_mag"):
            check_range(f"{name} [mag]", getattr(self, name), 10.0, 35.0)
        for name in ("kilonova_abs_mag", "host_abs_mag"):
            check_range(f"{name} [mag]", getattr(self, name), -30.0, -5.0)
        if is_concrete(self.spec_depth_mag) and is_concrete(self.phot_depth_mag):
            if not float(self.phot_depth_mag) >= float(self.spec_depth_mag):
                raise ValueError(
                    f"phot_depth_mag must be >= spec_depth_mag ({self.spec_depth_mag}), "
                    f"got {self.phot_depth_mag}"
                )
        check_range("mag_scatter [mag]", self.mag_scatter, 0.0, 5.0, lo_open=True)
        check_range("association", self.association, 0.0, 1.0)
        check_range("sigma_z_spec", self.sigma_z_spec, 0.0, 1.0)
        check_range("sigma_z0_phot", self.sigma_z0_phot, 0.0, 1.0)


class HostOdds(eqx.Module):
    """Per event: probabilities of an arcsecond position and of each kind of host redshift."""

    localised: Float[Array, "*n"]
    spectroscopic: Float[Array, "*n"]
    photometric: Float[Array, "*n"]

    @property
    def redshift(self) -> Float[Array, "*n"]:
        """Probability of a host redshift of either kind."""
        return self.spectroscopic + self.photometric


def combined_area(omega_gw_deg2, omega_inst_deg2) -> Float[Array, "*n"]:
    """The GW and instrument localisations combined [deg^2]: 1/Omega = 1/Omega_GW + 1/Omega_inst.

    Smooth in both; the smaller of the two when they differ much (the limit is the
    discrete "better of the two"); an infinite area (no localisation) drops out."""
    a, b = jnp.asarray(omega_gw_deg2, dtype=float), jnp.asarray(omega_inst_deg2, dtype=float)
    return 1.0 / (1.0 / a + 1.0 / b)


def distance_modulus(dl_mpc) -> Float[Array, "*n"]:
    """5 log10(d_L / 10 pc) of a distance d_L [Mpc]."""
    return 5.0 * jnp.log10(jnp.asarray(dl_mpc, dtype=float)) + 25.0


def search_probability(model: HostModel, area_deg2) -> Float[Array, "*n"]:
    """Probability that the optical search covers a localisation of `area_deg2` [deg^2]:
    [1 + (Omega/Omega_s)^k]^-1 (module docstring)."""
    return 1.0 / (1.0 + (jnp.asarray(area_deg2) / model.search_area_deg2) ** model.search_slope)


def host_odds(model: HostModel, inst: Instrument, dl_mpc, omega_gw_deg2) -> HostOdds:
    """`HostOdds` of events at distance `dl_mpc` [Mpc] with GW 90% areas `omega_gw_deg2`
    [deg^2] (inf: no GW localisation) whose burst `inst` detected (module docstring)."""
    mu = distance_modulus(dl_mpc)
    area = combined_area(omega_gw_deg2, inst.localisation_deg2)
    tiled = search_probability(model, area)
    bright = ndtr((model.search_depth_mag - model.kilonova_abs_mag - mu) / model.mag_scatter)
    localised = 1.0 - (1.0 - inst.xray_followup) * (1.0 - tiled * bright)
    host = localised * model.association
    spec = ndtr((model.spec_depth_mag - model.host_abs_mag - mu) / model.mag_scatter)
    phot = ndtr((model.phot_depth_mag - model.host_abs_mag - mu) / model.mag_scatter)
    return HostOdds(localised=localised, spectroscopic=host * spec, photometric=host * (phot - spec))


__all__ = [
    "SWIFT_REDSHIFT_FRACTION",
    "search_probability",
    "HostModel",
    "HostOdds",
    "combined_area",
    "distance_modulus",
    "host_odds",
]
