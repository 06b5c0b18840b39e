"""The host step of a joint-rate estimate: which joint GW + GRB events yield a host redshift,
of which kind, and the H0 information they then carry.

The joint events of `rates.joint_rates` are its jointly detectable sources, each with an
importance weight. `host_step` resamples `HOST_SOURCES` of them in proportion to that
weight times an upper bound of their host odds (the odds with an exact position, which
needs no GW area) and weighs each back by the bound, so the resample is spent on the
events that can have a host. It gives each its GW 90% sky area from the full 9x9 Fisher matrix at its drawn
inclination and detector state (`gw.localisation.sky_area`, every other parameter free),
and its `sirens.host.host_odds`. The H0 information per joint event is then the expected
Fisher matrix over the two kinds of redshift, each with its own redshift error in the
budget: spectroscopic events with `HostModel.sigma_z_spec`, photometric ones with
`HostModel.sigma_z0_phot` (1 + z); events with neither carry none.

The GW sky area changes the host odds only through the optical search, so it is skipped
(set to infinity) where the instrument's own area already gives the search a probability
within 1e-3 of 1 (`needs_gw_area`): every arcminute-class imager, not Fermi-GBM.
"""

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from jaxsiren._chunks import as_traced
from jaxsiren._compile import jit
from jaxsiren.analysis.inference import cosmology_fisher
from jaxsiren.cosmology import Cosmology, hubble_parameter
from jaxsiren.gw.fisher import fisher_matrix, invert_fisher, waveform_parameters
from jaxsiren.gw.localisation import sky_area
from jaxsiren.gw.network import Network
from jaxsiren.gw.waveform import SourceParams
from jaxsiren.sirens.counterpart import Instrument
from jaxsiren.sirens.error_budget import ErrorBudget, distance_derivative
from jaxsiren.sirens.host import HostModel, host_odds, search_probability

HOST_SOURCES = 1024
"""Joint events resampled for the host step: the host fraction's Monte Carlo error is
~0.5/sqrt(1024) = 1.6% absolute at most, well below the model's own uncertainty."""
_SEARCH_CERTAIN = 1e-3
"""The GW area is skipped where the instrument's own leaves the search at most this far from
certain: the odds then move by < 0.1%, below the resample's ~1.6% error."""


@dataclasses.dataclass(frozen=True)
class HostYield:
    """What the host step gives one joint-rate estimate."""

    fraction: float
    """Fraction of joint events with a host redshift (either kind)."""
    spectroscopic_fraction: float
    localised_fraction: float
    """Fraction with an arcsecond position (X-ray afterglow or kilonova)."""
    sigma_h0_over_h0_one_event: float
    """sigma(H0)/H0 per joint event with a host redshift (the host-redshift events of N give
    this / sqrt(N)); inf if none has one."""
    omega90_quantiles_deg2: dict
    """GW 90% sky area [deg^2] of the joint events: 50% and 90% quantiles (empty if skipped)."""
    n_resampled: int


@jit
def _upper_bound(host, inst, dl):
    """Each event's host-redshift odds with an exact position (no GW area needed)."""
    return host_odds(host, inst, dl, jnp.zeros_like(dl)).redshift


@jit
def _odds_and_errors(host, inst, budget, cosmo, z, dl, omega, sigma_inst, scale):
    """Host odds and, per kind of redshift, each event's sigma_tot [Mpc] over the square
    root of its weight (probability x resampling scale / n): the events' information."""
    odds = host_odds(host, inst, dl, omega)
    fiducial = (distance_derivative(cosmo, z), hubble_parameter(cosmo, z))
    kinds = (
        (
            odds.spectroscopic,
            eqx.tree_at(lambda b: (b.sigma_z, b.sigma_z0_phot), budget, (host.sigma_z_spec, 0.0)),
        ),
        (
            odds.photometric,
            eqx.tree_at(lambda b: (b.sigma_z, b.sigma_z0_phot), budget, (0.0, host.sigma_z0_phot)),
        ),
    )
    n = z.shape[0]
    # prob = 0 gives an error of ~1e150 d_L: no information, and no division by zero.
    out = [
        kind.total_at(sigma_inst, z, dl, *fiducial) / jnp.sqrt(jnp.maximum(p, 1e-300) / n)
        for p, kind in kinds
    ]
    return odds, out


def needs_gw_area(host: HostModel, inst: Instrument) -> bool:
    """Whether the GW sky area can change the host odds (module docstring)."""
    return bool(1.0 - float(search_probability(host, inst.localisation_deg2)) > _SEARCH_CERTAIN)


def host_step(
    key,
    *,
    events: SourceParams,
    z: np.ndarray,
    weight: np.ndarray,
    state_mask: np.ndarray | None,
    sigma_inst: np.ndarray,
    network: Network,
    instrument: Instrument,
    host: HostModel,
    budget: ErrorBudget,
    cosmo: Cosmology,
    n_resampled: int = HOST_SOURCES,
) -> HostYield:
    """The `HostYield` of joint events `events` (at their drawn inclinations) with
    redshifts `z`, joint-detection weights `weight`, instrumental d_L errors `sigma_inst`
    [Mpc] and, with duty cycles, the 0/1 mask of detectors on for each (`state_mask`,
    (n, n_det); None: all on). Module docstring for the method."""
    traced = as_traced((host, budget, cosmo))
    # The odds with a perfect localisation bound each event's odds from above: resampled in
    # proportion to weight x bound, each event then counts bound-weighted mean / bound, so
    # the resample spends itself on events that can have a host (most far GBM events cannot).
    bound = np.asarray(_upper_bound(traced[0], instrument, np.asarray(events.dl)))
    wb = np.asarray(weight, float) * bound
    if not wb.sum() > 0:
        return HostYield(0.0, 0.0, 0.0, float("inf"), {}, int(n_resampled))
    # Resampled on the host from the key's bits: no device program for a categorical draw.
    rng = np.random.default_rng(np.asarray(jax.random.key_data(key)).ravel())
    pick = rng.choice(wb.shape[0], n_resampled, p=wb / wb.sum())
    scale = wb.sum() / np.sum(weight) / bound[pick]
    ev = jax.tree.map(lambda x: np.asarray(x)[pick], events)
    omega = np.full(n_resampled, np.inf)
    if needs_gw_area(host, instrument):
        every = waveform_parameters(network)
        if state_mask is None:
            fim = np.asarray(fisher_matrix(ev, network, every))
        else:
            per = np.asarray(fisher_matrix(ev, network, every, per_detector=True))
            fim = np.einsum("nd,ndij->nij", np.asarray(state_mask, float)[pick], per)
        omega = np.asarray(sky_area(fim, ev, every))
    zr = z[pick]
    odds, sigmas = _odds_and_errors(
        traced[0], instrument, *traced[1:], zr, np.asarray(ev.dl), omega, np.asarray(sigma_inst)[pick], scale
    )
    spec, phot, loc = (np.asarray(x) * scale for x in (odds.spectroscopic, odds.photometric, odds.localised))
    sigmas = [np.asarray(x) for x in sigmas]
    fraction = float(np.mean(spec + phot))
    sigma_h0 = np.inf
    if fraction > 0:
        f_joint = cosmology_fisher(cosmo, np.concatenate([zr, zr]), np.concatenate(sigmas))
        # Information per host-redshift event: that per joint event over the fraction.
        cov = np.asarray(invert_fisher(np.asarray(f_joint) / fraction).cov)
        sigma_h0 = float(np.sqrt(cov[0, 0])) / float(cosmo.H0)
    # Quantiles of the areas where they were computed (inf: a detector state that cannot
    # localise, e.g. one interferometer on); none where the instrument's area suffices.
    quantiles = {}
    if needs_gw_area(host, instrument):
        # No interpolation between order statistics: inf - inf would be NaN.
        quantiles = {f"{q:g}": float(np.quantile(omega, q, method="inverted_cdf")) for q in (0.5, 0.9)}
    return HostYield(
        fraction=fraction,
        spectroscopic_fraction=float(np.mean(spec)),
        localised_fraction=float(np.mean(loc)),
        sigma_h0_over_h0_one_event=sigma_h0,
        omega90_quantiles_deg2=quantiles,
        n_resampled=int(n_resampled),
    )


__all__ = ["HOST_SOURCES", "HostYield", "host_step", "needs_gw_area"]
