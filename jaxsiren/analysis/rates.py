"""Joint GW + short-GRB detections per year, their distributions, the inclination prior a
jet model implies, and the years of observation a target sigma(H0)/H0 needs.

The population's redshift distribution is normalised to a local BNS rate R0 [Gpc^-3
yr^-1]: the all-sky rate is R0 * int R_m(z)/R_m(0) dV_C/dz /(1+z) dz over (0, z_max).
For N sources drawn from it (sky, masses, t_c, psi, phi_c; redshifts from a proposal
tilted towards z = 0 and importance-weighted, `Z_TILT`), the inclination is not drawn
but integrated on a grid: the network SNR is exactly a quadratic form in (1 + v^2, v)
(the strain is (1+v^2) F+ h + 2 i v Fx h), so one pass over each source's strain (its
plus and cross SNR^2, `polarisation_snr2`) gives rho(v) for every v. A source at node
iota_j is then GW-detected if rho > rho_th and GRB-detected with
`counterpart.detection_probability`; the joint fraction is the mean over sources of
int sin(iota) P_GW P_GRB d(iota) on [0, pi/2] (face-off folded onto face-on), times the
instrument's sky fraction and duty cycle.

sigma(H0)/H0: each source gets one inclination drawn from its joint-detection weights,
its (d_L, v) Fisher matrix (from the same plus and cross SNR^2: `polarisation_fisher`),
its d_L error under the implied prior, lensing added; the Lambda-CDM Fisher of the
events, weighted by each source's joint-detection probability, is the information per
joint event, so N events give sigma/sqrt(N).
"""

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np

from jaxsiren._checks import require_x64
from jaxsiren._chunks import as_traced
from jaxsiren._compile import jit
from jaxsiren._quadrature import isotropic_inclination_rule
from jaxsiren.analysis.host_step import HOST_SOURCES, HostYield, host_step
from jaxsiren.analysis.inference import cosmology_fisher
from jaxsiren.analysis.selection import (
    GWSelection,
    _check_selection,
    gw_selection,
    observing_masks,
    observing_states,
    snr_at,
)
from jaxsiren.cosmology import Cosmology
from jaxsiren.gw.duty_cycle import cycled
from jaxsiren.gw.fisher import invert_fisher, polarisation_fisher
from jaxsiren.gw.network import Network
from jaxsiren.gw.waveform import SourceParams
from jaxsiren.sirens.conditioned_prior import Z_EDGES, RedshiftBinnedPrior, redshift_bin
from jaxsiren.sirens.counterpart import DEFAULT_FLUX_TAU, Instrument, Jet, detection_probability
from jaxsiren.sirens.distance_errors import distance_error
from jaxsiren.sirens.error_budget import ErrorBudget, total_error
from jaxsiren.sirens.host import HostModel
from jaxsiren.sirens.population import (
    Population,
    merger_rate,
    redshift_density,
)
from jaxsiren.sirens.priors import TabulatedPrior

DEFAULT_LOCAL_RATE = 300.0
"""Local BNS merger rate [Gpc^-3 yr^-1]: the fiducial of Nitz & Dal Canton 2021
(arXiv:2106.15259), inside the LVK range 10-1700 (as cited by Ronchini et al. 2022)."""
IMPLIED_PRIOR_SOURCES = 16_384
"""Sources behind a configuration's jet-implied inclination prior (`pipeline.simulate`, `Design`)."""
N_IOTA = 513
"""Nodes of the inclination grid on [0, pi/2] (0.18 deg apart: ~12 per core of 2.1 deg)."""
_SOURCE_BLOCK = 2048


def bns_rate_per_yr(cosmo: Cosmology, pop: Population, local_rate=DEFAULT_LOCAL_RATE, n_z: int = 4001):
    """All-sky BNS mergers per observer-frame year on (0, z_max) for local rate R0 [Gpc^-3 yr^-1]."""
    return _bns_rate_per_yr(*as_traced((cosmo, pop, local_rate)), int(n_z))


@jit
def _bns_rate_per_yr(cosmo, pop, local_rate, n_z):
    z = jnp.linspace(0.0, pop.z_max, n_z)
    density = redshift_density(cosmo, pop, z) / merger_rate(cosmo, pop, 0.0)  # Mpc^3 per unit z
    return local_rate * 1e-9 * jnp.trapezoid(density, z)


@dataclasses.dataclass(frozen=True, eq=False)
class JointEvents:
    """The sources behind a joint-rate estimate that GW and GRB can detect together, each at
    one inclination (and detector state) drawn from its joint-detection weights: a
    GRB-selected sample, each event weighted by `weight` (resample in proportion to it for
    events as the sky gives them)."""

    params: SourceParams
    """The events (numpy fields), v at the drawn inclination."""
    z: np.ndarray
    weight: np.ndarray
    """Importance-weighted joint-detection weight of each event (any normalisation)."""
    fisher: np.ndarray
    """(n, 2, 2) (d_L, v) Fisher block of each at its inclination and detector state."""


@dataclasses.dataclass(frozen=True, eq=False)
class JointRates:
    """Joint GW + GRB detection statistics of one network, jet and instrument."""

    network: str
    jet: str
    instrument: str
    local_rate: float
    """R0 [Gpc^-3 yr^-1]."""
    bns_rate_per_yr: float
    """All-sky mergers per year on (0, z_max)."""
    gw_rate_per_yr: float
    """Mergers above the SNR threshold per year."""
    grb_rate_per_yr: float
    """Prompt emissions above the instrument's threshold, in view, per year (GW or not)."""
    joint_rate_per_yr: float
    z_quantiles: dict
    """Redshift of joint events: 10%, 50% and 90% quantiles."""
    iota_quantiles_deg: dict
    """Inclination [deg] of joint events: 50%, 90% and 99% quantiles."""
    sigma_h0_over_h0_one_event: float
    """sigma(H0)/H0 per joint event (sigma for N events is this / sqrt(N)); H0, Om free; each
    event analysed with the inclination prior of its redshift (`prior_by_z`)."""
    sigma_h0_over_h0_one_event_pooled: float
    """The same with one pooled prior (`prior`) for every event."""
    prior: TabulatedPrior
    """The inclination prior of the joint events (`TabulatedPrior`), pooled over redshift."""
    prior_by_z: RedshiftBinnedPrior
    """p(iota | z, GW and GRB detected): one prior per redshift bin (`Z_EDGES`)."""
    n_sources: int
    host: HostYield | None = None
    """The host step (`host_step`), if asked for: host-redshift fraction and sigma(H0)."""
    events: JointEvents | None = None
    """The jointly detectable sources at their drawn inclinations (`JointEvents`)."""

    @property
    def host_rate_per_yr(self) -> float:
        """Joint events per year with a host redshift (the joint rate without a host step)."""
        return self.joint_rate_per_yr * (1.0 if self.host is None else self.host.fraction)

    def events_for(self, target: float) -> float:
        """Sirens for sigma(H0)/H0 = target: joint events, or with a host step the joint
        events with a host redshift."""
        one = self.sigma_h0_over_h0_one_event if self.host is None else self.host.sigma_h0_over_h0_one_event
        return (one / target) ** 2

    def years_for(self, target: float) -> float:
        """Years of observation for sigma(H0)/H0 = target (inf if there are no sirens)."""
        if not self.host_rate_per_yr > 0:
            return float("inf")
        return self.events_for(target) / self.host_rate_per_yr

    def to_dict(self) -> dict:
        return {
            "network": self.network,
            "jet": self.jet,
            "instrument": self.instrument,
            "local_rate_Gpc3_yr": self.local_rate,
            "bns_rate_per_yr": self.bns_rate_per_yr,
            "gw_rate_per_yr": self.gw_rate_per_yr,
            "grb_rate_per_yr": self.grb_rate_per_yr,
            "joint_rate_per_yr": self.joint_rate_per_yr,
            "z_quantiles": self.z_quantiles,
            "iota_quantiles_deg": self.iota_quantiles_deg,
            "sigma_H0_over_H0_one_event": self.sigma_h0_over_h0_one_event,
            "sigma_H0_over_H0_one_event_pooled_prior": self.sigma_h0_over_h0_one_event_pooled,
            "z_edges": [float(x) for x in Z_EDGES[:-1]],
            "joint_fraction_by_z": [float(x) for x in self.prior_by_z.weights],
            "mean_iota_deg_by_z": [float(x) for x in self.prior_by_z.mean_iota_deg],
            "events_to_1pct_H0": self.events_for(0.01),
            "years_to_1pct_H0": self.years_for(0.01),
            "years_to_0.5pct_H0": self.years_for(0.005),
            "n_sources": self.n_sources,
            **({} if self.host is None else {
                "host_redshift_fraction": self.host.fraction,
                "spectroscopic_fraction": self.host.spectroscopic_fraction,
                "localised_fraction": self.host.localised_fraction,
                "host_rate_per_yr": self.host_rate_per_yr,
                "sigma_H0_over_H0_one_host_event": self.host.sigma_h0_over_h0_one_event,
                "omega90_quantiles_deg2": self.host.omega90_quantiles_deg2,
            }),
        }  # fmt: skip


@functools.partial(jax.jit, static_argnames=("inst",))
def _block_sums(quad, prob, z, dl, r, key, iota, w, jet: Jet, inst: Instrument, threshold, flux_tau, z_bin):
    """One block of sources on the inclination grid, reduced on the device.

    `quad` is each source's (A, B) in each detector state, (S, block) each, and `prob` the
    states' probabilities. Returns per source the isotropic averages of P_GW, P_GRB (not
    x in-view) and P_GW P_GRB, each the expectation over the states; per node the
    importance-weighted sum of P_GW P_GRB; and per source one (state, node) pair drawn
    from its joint-detection weights (-1 where it has none), as one index state * N_IOTA
    + node. Padded sources carry r = 0.
    """
    v = jnp.cos(iota)
    p_gw = (snr_at(quad, v) > threshold) * prob[:, None, None]  # (S, block, N_IOTA)
    p_grb = detection_probability(jet, inst, z[:, None], dl[:, None], v, tau=flux_tau, in_view=False)
    q = w * p_gw * p_grb
    flat = jnp.moveaxis(q, 0, 1).reshape(q.shape[1], -1)  # (block, S * N_IOTA)
    logits = jnp.where(flat > 0, jnp.log(jnp.where(flat > 0, flat, 1.0)), -jnp.inf)
    choice = jnp.where(jnp.any(flat > 0, -1), jax.random.categorical(key, logits, axis=-1), -1)
    both = r[:, None] * jnp.sum(p_gw, 0) * p_grb  # (block, N_IOTA)
    # Per redshift bin (`Z_EDGES`): one-hot (block, K) against the node sums.
    by_z = jax.nn.one_hot(z_bin, len(Z_EDGES) - 1, dtype=both.dtype).T @ both
    return jnp.sum(w * jnp.sum(p_gw, 0), -1), jnp.sum(w * p_grb, -1), jnp.sum(flat, -1), by_z, choice


def joint_rates(
    key,
    *,
    network: Network,
    snr_threshold: float,
    jet: Jet,
    instrument: Instrument,
    cosmo: Cosmology,
    population: Population,
    local_rate: float = DEFAULT_LOCAL_RATE,
    n_sources: int = 20_000,
    flux_tau=DEFAULT_FLUX_TAU,
    jet_name: str = "",
    selection: GWSelection | None = None,
    error_budget: ErrorBudget | None = None,
    host: HostModel | None = None,
    host_sources: int = HOST_SOURCES,
) -> JointRates:
    """Joint GW + GRB rates, distributions, implied prior and sigma(H0) per event (module docstring).

    `selection`: the sources and SNRs from ``gw_selection`` with the same key, network,
    cosmology, population and n_sources (checked), to share them between jets and
    instruments; the result is the same as without it. `error_budget` (default: the paper's,
    lensing alone) sets each joint event's sigma_tot, and so sigma(H0) and the events to 1%.
    `host`: the host step (`host_step`, on `host_sources` resampled joint events); the
    events and years to a target then count only joint events with a host redshift, each
    with its kind's redshift error.
    """
    require_x64("jaxsiren.joint_rates")
    if not local_rate > 0:
        raise ValueError(f"local_rate must be > 0 [Gpc^-3 yr^-1], got {local_rate}")
    if not snr_threshold > 0:
        raise ValueError(f"snr_threshold must be > 0, got {snr_threshold}")
    if selection is None:
        selection = gw_selection(
            key, network=network, cosmo=cosmo, population=population, n_sources=n_sources
        )
    else:
        _check_selection(selection, key, network, cosmo, population, n_sources)
    _, key_iota = jax.random.split(key)
    params, z, r = selection.params, selection.z, selection.weight
    quad, prob = observing_states(network, selection.quad)
    iota, w = (jnp.asarray(x) for x in isotropic_inclination_rule(N_IOTA))
    # Blocks of sources bound the (S, block, N_IOTA) grids in memory; one compiled program.
    block = max(64, _SOURCE_BLOCK >> int(np.ceil(np.log2(len(prob)))))
    pad = -n_sources % block
    padded = [np.concatenate([x, np.repeat(x[:, -1:], pad, 1)], 1) for x in quad]
    padded += [np.concatenate([x, np.repeat(x[-1:], pad)]) for x in (z, params.dl)]
    padded.append(np.concatenate([r, np.zeros(pad)]))
    z_bin = redshift_bin(padded[2])
    blocks = []
    for lo in range(0, n_sources, block):
        a, b = (x[:, lo : lo + block] for x in padded[:2])
        zb, dlb, rb = (x[lo : lo + block] for x in padded[2:])
        key_b = jax.random.fold_in(key_iota, lo)
        out = _block_sums((a, b), prob, zb, dlb, rb, key_b, iota, w, jet, instrument, snr_threshold, flux_tau,
                          z_bin[lo : lo + block])  # fmt: skip
        blocks.append(jax.tree.map(np.asarray, out))
    gw, grb, joint, _, choice = (np.concatenate([blk[k] for blk in blocks])[:n_sources] for k in range(5))
    by_z = sum(blk[3] for blk in blocks)  # (K, N_IOTA)
    both = by_z.sum(0)
    w_src = joint * r  # joint-detection weight of each source, importance-weighted
    rate = float(bns_rate_per_yr(cosmo, population, local_rate))
    eff = instrument.efficiency
    iota_np = np.asarray(iota)
    density = np.sin(iota_np) * both  # p(iota) of joint events, up to normalisation
    if not density.sum() > 0:
        raise ValueError(
            f"no joint detections among {n_sources} sources ({instrument.name}, threshold "
            f"{instrument.threshold}); raise n_sources or check the jet and instrument"
        )
    prior = TabulatedPrior.from_density(iota_np, density)
    by_z_prior = RedshiftBinnedPrior.from_node_sums(iota_np, by_z, prior)
    z_order = np.argsort(z)
    z_cdf = np.cumsum(w_src[z_order]) / w_src.sum()
    # sigma(H0) per joint event: one inclination per jointly detectable source.
    hit = w_src > 0
    state, node = np.divmod(choice[hit], N_IOTA)
    v_hit = np.cos(iota_np[node])
    ev = jax.tree.map(lambda x: x[hit], params)
    ev = dataclasses.replace(ev, v=v_hit)
    # The (d_L, v) Fisher at the drawn inclination and detector state from the SNR
    # quadratic form already computed (A = plus, B = 4 cross): no second pass over the
    # strains (`polarisation_fisher`).
    a_hit, b_hit = (x[state, np.nonzero(hit)[0]] for x in quad)
    fim = polarisation_fisher(a_hit, b_hit / 4.0, ev.dl, ev.v)
    # Each event analysed with the prior of its redshift bin (the pooled one: `pooled`).
    err = by_z_prior.distance_error(fim, ev.dl, ev.v, z[hit])
    err_pooled = distance_error(fim, ev.dl, ev.v, prior)
    budget = ErrorBudget() if error_budget is None else error_budget
    weight = w_src[hit] / w_src[hit].sum()

    def sigma_h0_of(sigma_inst):
        sigma = np.asarray(_total_errors(budget, sigma_inst, z[hit], ev.dl, cosmo))
        f_one = cosmology_fisher(cosmo, z[hit], sigma / np.sqrt(weight))
        return float(np.sqrt(np.asarray(invert_fisher(f_one).cov)[0, 0])) / float(cosmo.H0)

    sigma_h0 = sigma_h0_of(err.sigma)
    found = None
    if host is not None:
        masks = observing_masks(network)[0] if cycled(network) else None
        found = host_step(
            jax.random.fold_in(key, 11), events=ev, z=z[hit], weight=w_src[hit],
            state_mask=None if masks is None else masks[state], sigma_inst=np.asarray(err.sigma),
            network=network, instrument=instrument, host=host, budget=budget, cosmo=cosmo,
            n_resampled=host_sources,
        )  # fmt: skip
    return JointRates(
        network=network.name,
        jet=jet_name or jet.profile,
        instrument=instrument.name,
        local_rate=float(local_rate),
        bns_rate_per_yr=rate,
        gw_rate_per_yr=rate * float(np.mean(gw * r)),
        grb_rate_per_yr=rate * eff * float(np.mean(grb * r)),
        joint_rate_per_yr=rate * eff * float(np.mean(w_src)),
        z_quantiles={f"{q:g}": float(np.interp(q, z_cdf, z[z_order])) for q in (0.1, 0.5, 0.9)},
        iota_quantiles_deg={
            f"{q:g}": float(np.degrees(np.interp(q, prior.cdf, prior.iota))) for q in (0.5, 0.9, 0.99)
        },
        sigma_h0_over_h0_one_event=sigma_h0,
        sigma_h0_over_h0_one_event_pooled=sigma_h0_of(err_pooled.sigma),
        prior=prior,
        prior_by_z=by_z_prior,
        events=JointEvents(params=ev, z=z[hit], weight=w_src[hit], fisher=np.asarray(fim)),
        n_sources=int(n_sources),
        host=found,
    )


@jax.jit
def _total_errors(budget: ErrorBudget, sigma_inst, z, dl, cosmo):
    """sigma_tot [Mpc] of the joint events under `budget`: one program, not one per term."""
    e = budget.errors(cosmo, z, dl)
    return total_error(sigma_inst, e.lensing, e.peculiar_velocity, e.redshift)


__all__ = ["DEFAULT_LOCAL_RATE", "JointEvents", "JointRates", "bns_rate_per_yr", "joint_rates"]
