r"""The forecast as a differentiable function of the design: sigma(H0)/H0 and its gradient.

`forecast(design, sample)` maps a `Design` (the continuous knobs of a study: every
detector's latitude, longitude, arm angle and noise scale, the counterpart's sigma_v or
sigma_iota, the SNR threshold, the catalog size) and a fixed `PopulationSample` to the
Lambda-CDM errors of a catalog of `n_events` detected sirens, as one pure JAX function:
``jax.grad(lambda d: forecast(d, sample).sigma_H0_over_H0)(design)`` is a `Design` of
gradients.

Estimator (fixed-sample Monte Carlo, reparameterised). The sources are drawn once
(`population_sample`); what depends on the design is computed from them:

* v of each source is reparameterised: $v_i = 1 - \sigma_v |\xi_i|$ (clipped to [0, 1];
  face-on population, paper Sec. 2.4) or $v_i = \cos(\sigma_\iota |\xi_i|)$ (jet), with
  the standard-normal $\xi_i$ fixed, so d v_i/d sigma_v exists;
* each source's (d_L, v) Fisher block by jacfwd on the design's network, its SNR
  $\rho_i = d_L \sqrt{\Gamma_{dd}}$ (exact: d h/d d_L = -h/d_L), its d_L error by
  `distance_error` (truncated posterior, the catalog's) and the design's error budget
  (`ErrorBudget`: lensing, peculiar velocity, host redshift) in quadrature;
* smooth selection: a detection weight $w_i = \Phi((\rho_i - \rho_{th})/\tau)$, the normal
  CDF, whose tau -> 0 limit is the catalog's hard cut $\rho_i > \rho_{th}$;
* with a counterpart model (`Design.counterpart` = (jet, instrument)) the sources are
  isotropic, $v_i = \Phi(\xi_i)$, and $w_i$ is multiplied by the GRB's detection
  probability (`counterpart.detection_probability`, smooth), so gradients reach the jet;
* detectors with duty cycles: every quantity above per on/off state of the detectors
  (`jaxsiren.gw.duty_cycle`), the weights times the state's probability (the exact
  expectation, smooth in the duty cycles);
* the expected cosmology Fisher of a catalog of N detected events,
  $F = N \sum_i w_i J_i J_i^T/\sigma_{tot,i}^2 / \sum_i w_i$ with $J_i = \partial d_L(z_i)/
  \partial(H_0, \Omega_m)$ at the fiducial cosmology. N is `n_events`, or with
  `observing_years` T the events T brings, $N = R_0 T\, \dot N_1\, \bar w\, f_c$: the
  local rate, the all-sky mergers per year per unit rate, the mean weight (GW selection,
  duty cycles and the GRB's detection probability) and `counterpart_fraction` $f_c$, so
  that a network is compared at a fixed time, as it is bought.

Default tau = 1: the matched-filter SNR of a real detection scatters about the optimal SNR
with unit variance, so Phi(rho - rho_th) is the probability that a source of optimal SNR
rho is found above threshold; it also keeps the weights smooth on the scale of the sample's
SNR spacing. Its forecast stays within the seed scatter of the hard-cut catalogs (tests
and REPORT.md); pass a smaller tau for the hard cut's limit.

Gradients flow through the detectors' geometry (`jnp` trigonometry of the arm angles),
the whitening weights (noise_scale), the priors and the weights; the noise tables and
quadrature grids are data, held fixed (their gradient is zero by `stop_gradient`). Memory
stays bounded: events run in chunks under `lax.map`, each chunk rematerialised
(`jax.checkpoint`) in the backward pass.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.scipy.special import ndtr
from jaxtyping import Array

from jaxsiren._checks import check_range, require_x64
from jaxsiren._chunks import DEFAULT_CHUNK, as_traced, event_mesh
from jaxsiren._compile import jit
from jaxsiren.analysis.rates import DEFAULT_LOCAL_RATE, bns_rate_per_yr
from jaxsiren.analysis.selection import Z_TILT, tilted_table
from jaxsiren.cosmology import FlatLambdaCDM, hubble_parameter, luminosity_distance
from jaxsiren.gw.duty_cycle import on_states, state_probabilities
from jaxsiren.gw.fisher import fisher_matrix
from jaxsiren.gw.network import Network
from jaxsiren.gw.waveform import SourceParams
from jaxsiren.sirens.conditioned_prior import redshift_bin
from jaxsiren.sirens.counterpart import Instrument, Jet, detection_probability
from jaxsiren.sirens.distance_errors import METHODS, distance_error
from jaxsiren.sirens.error_budget import ErrorBudget, distance_derivative
from jaxsiren.sirens.exact_posterior import DistancePrior
from jaxsiren.sirens.population import draw_sources, redshift_table
from jaxsiren.sirens.priors import FaceOnPrior, Prior, PriorTable
from jaxsiren.study.assemble import (
    cosmology_of,
    counterpart_of,
    error_budget_of,
    joint_rates_of,
    network_of,
    population_of,
    priors_from,
)
from jaxsiren.study.config import Configuration

DEFAULT_TAU = 1.0
PRIOR_KINDS = ("face_on", "measured_v", "jet", "implied")


class Design(eqx.Module):
    """The continuous knobs of a study (pytree leaves) and its structural choices (static).

    Leaves: ``network.detectors[k].latitude / .longitude / .gamma / .zeta / .noise_scale``
    (rad; noise_scale a: S_n -> a^2 S_n) and ``.duty_cycle`` (where not None),
    ``network.f_low`` [Hz] (the inner products' lower limit, >= the grid's start f_lower),
    `sigma_v`, `sigma_iota` [rad], `snr_threshold`, `n_events` or `observing_years`,
    `local_rate`, `counterpart_fraction`, and the `error_budget`'s numbers. The detectors'
    noise tables and the quadrature grids are leaves too but are held fixed by `forecast`
    (zero gradient).
    """

    network: Network
    sigma_v: float | Array
    """Width of the Gaussian counterpart prior on v (and of the face-on population)."""
    sigma_iota: float | Array
    """Width of the Gaussian jet [rad] (prior "jet")."""
    snr_threshold: float | Array
    n_events: float | Array | None
    """Detected events in the catalog (the paper: 1,000); None with `observing_years`."""
    prior: str = eqx.field(static=True, default="face_on")
    """"face_on", "measured_v", "jet" (as `Configuration.prior`) or "implied" (then
    `analysis_prior` is the prior, e.g. ``joint_rates(...).prior``)."""
    counterpart: tuple[Jet, Instrument] | None = None
    """(jet, instrument): sources are isotropic and weighted by their GRB's detection
    probability as well (the jet's parameters are leaves, so gradients reach them)."""
    analysis_prior: Prior | PriorTable | None = None
    """The analysis prior when `prior` is "implied" (held as given: not recomputed per design):
    one prior, or a `PriorTable` of the redshift bins of `jaxsiren.sirens.conditioned_prior`,
    each source analysed with its bin's row. `from_config` gives the latter
    (``joint_rates(...).prior_by_z.table()``): the pooled prior, one for every redshift, is
    too narrow for nearby events (sigma(H0)/H0 per joint event 4.8% with it against 5.8%,
    ET, GBM)."""
    error_budget: ErrorBudget = eqx.field(default_factory=ErrorBudget)
    """Lensing, peculiar-velocity and host-redshift terms; its numbers are leaves (default:
    the paper's budget, lensing alone)."""
    observing_years: float | Array | None = None
    """Observing time T [yr]. Given, the catalog holds the events T years bring (module
    docstring) instead of `n_events`."""
    local_rate: float | Array = DEFAULT_LOCAL_RATE
    """Local BNS merger rate R0 [Gpc^-3 yr^-1] of a per-year forecast."""
    counterpart_fraction: float | Array | None = None
    """The fraction of detected mergers that get a counterpart and a host redshift, in
    (0, 1]: a per-year forecast without a counterpart model needs it (with one, it is a
    further factor on the GRB's detection probability, e.g. the chance of a host redshift)."""
    method: str = eqx.field(static=True, default="posterior")
    """How each event's d_L error follows from its Fisher block (`distance_error`):
    "posterior" (the paper's), "gaussian", or "exact" (the exact (d_L, v) posterior, a d_L
    prior uniform in comoving volume of the sample's cosmology)."""

    def __check_init__(self):
        if self.method not in METHODS:
            raise ValueError(f"method must be one of {METHODS}, got {self.method!r}")
        if self.prior not in PRIOR_KINDS:
            raise ValueError(f"prior must be one of {PRIOR_KINDS}, got {self.prior!r}")
        if (self.prior == "implied") != (self.analysis_prior is not None):
            raise ValueError('prior "implied" and analysis_prior go together: give both or neither')
        check_range("sigma_v", self.sigma_v, 0.0, 1.0, lo_open=True)
        check_range("sigma_iota [rad]", self.sigma_iota, 0.0, np.pi / 2, lo_open=True)
        check_range("snr_threshold", self.snr_threshold, 0.0, np.inf, lo_open=True, hi_open=True)
        if self.observing_years is None:
            if self.n_events is None:
                raise ValueError("a design needs n_events or observing_years")
            check_range("n_events", self.n_events, 0.0, np.inf, lo_open=True, hi_open=True)
            return
        check_range("observing_years [yr]", self.observing_years, 0.0, np.inf, lo_open=True, hi_open=True)
        check_range("local_rate [Gpc^-3 yr^-1]", self.local_rate, 0.0, np.inf, lo_open=True, hi_open=True)
        if self.counterpart is None and self.counterpart_fraction is None:
            raise ValueError(
                "a per-year forecast needs a counterpart model (counterpart=(jet, instrument)) or "
                "counterpart_fraction in (0, 1]: not every GW detection is a bright siren"
            )
        if self.counterpart_fraction is not None:
            check_range("counterpart_fraction", self.counterpart_fraction, 0.0, 1.0, lo_open=True)

    @classmethod
    def from_config(
        cls, cfg: Configuration, *, observing_years=None, counterpart_fraction=None, **grid
    ) -> "Design":
        """The design of a configuration (its network, prior widths, threshold, catalog size,
        counterpart; prior "implied" is computed once here by `joint_rates`). With
        `observing_years` the catalog is the events of that time at the configuration's
        local rate (`counterpart_fraction` as `Design`'s)."""
        net = network_of(cfg, **grid)
        implied = joint_rates_of(cfg, **grid).prior_by_z.table() if cfg.prior == "implied" else None
        return cls(
            network=net,
            sigma_v=float(cfg.sigma_v),
            sigma_iota=float(cfg.jet_width),
            snr_threshold=float(cfg.threshold),
            n_events=float(cfg.n_events),
            prior=cfg.prior,
            counterpart=counterpart_of(cfg),
            analysis_prior=implied,
            error_budget=error_budget_of(cfg),
            observing_years=None if observing_years is None else float(observing_years),
            local_rate=cfg.effective_local_rate,
            counterpart_fraction=None if counterpart_fraction is None else float(counterpart_fraction),
            method=cfg.method,
        )


class PopulationSample(eqx.Module):
    """A fixed draw of sources: everything that does not depend on the design."""

    params: SourceParams
    """The sources (their v is replaced by the design's draw, see `inclination_of`)."""
    z: Array
    xi: Array
    """Standard-normal deviate of each source's inclination draw."""
    ddl_dz: Array
    """d d_L/dz of the fiducial cosmology at each source [Mpc]."""
    hubble: Array
    """H(z) of the fiducial cosmology at each source [km/s/Mpc]."""
    dl_jacobian: Array
    """d d_L/d(H0, Om) at each z [Mpc per (km/s/Mpc), Mpc], shape (n, 2)."""
    cosmo: FlatLambdaCDM
    mergers_per_yr_per_local_rate: Array
    """All-sky mergers per observer-frame year of the population on (0, z_max) for a
    local rate of 1 Gpc^-3 yr^-1 (`bns_rate_per_yr`): what a per-year forecast scales."""
    importance: Array
    """p(z)/q(z) of each source: 1, or with ``tilt=True`` the weight of a draw from the
    tilted q(z) ~ p(z)/(z + Z_TILT) of the joint rates (rare nearby events)."""


def population_sample(cfg: Configuration, key, n_sources: int, *, tilt: bool = False) -> PopulationSample:
    """`n_sources` sources of the configuration's population (seeded by `key`).

    The same stream as `simulate_catalog` with the same key (source i from
    ``fold_in(fold_in(key, 0), i)``, its inclination deviate the one the catalog's prior
    draws from), so a forecast and a catalog see the same sources. ``tilt=True`` draws
    the redshifts from the joint rates' tilted proposal instead, each source weighted by
    p/q (`importance`): for GRB-selected events, nearby and rare, whose fraction an
    untilted sample of thousands estimates from a handful of sources.
    """
    require_x64("jaxsiren.population_sample")
    if not isinstance(n_sources, int) or n_sources < 1:
        raise ValueError(f"n_sources must be a positive integer, got {n_sources!r}")
    cosmo, pop = cosmology_of(cfg), population_of(cfg)
    key_src = jax.random.fold_in(key, 0)
    index = np.arange(n_sources)  # host indices: the draw program's blocks, no iota program
    table = redshift_table(cosmo, pop)
    if tilt:
        table, tilt_norm = tilted_table(table)
    src = draw_sources(key_src, index, table, pop, FaceOnPrior(1.0), cosmo)
    importance = tilt_norm * (np.asarray(src.z) + Z_TILT) if tilt else np.ones(n_sources)
    return PopulationSample(
        params=src.params,
        z=src.z,
        xi=src.xi,
        ddl_dz=distance_derivative(cosmo, src.z),
        hubble=hubble_parameter(cosmo, src.z),
        dl_jacobian=_distance_jacobian(np.array([cosmo.H0, cosmo.Om], dtype=float), src.z),
        cosmo=cosmo,
        mergers_per_yr_per_local_rate=jnp.asarray(bns_rate_per_yr(cosmo, pop, 1.0)),
        importance=jnp.asarray(importance),
    )


@jax.jit
def _distance_jacobian(h0_om, z):
    """d d_L / d(H0, Om) [Mpc per km/s/Mpc, Mpc] of flat Lambda-CDM at each z, (n, 2): one
    compiled program per sample size (eagerly, jacfwd would compile one per operation)."""
    return jax.jacfwd(lambda p: luminosity_distance(FlatLambdaCDM(H0=p[0], Om=p[1]), z))(h0_om)


def inclination_of(design: Design, xi):
    """v of each source from its deviate under the design's drawn prior (`Prior.v_from_deviate`):
    1 - sigma_v |xi| clipped to [0, 1] (face-on population) or |cos(sigma_iota xi)| (jet);
    with a counterpart model, isotropic: v = Phi(xi), uniform on [0, 1]."""
    if design.counterpart is not None:
        return ndtr(xi)
    return priors_from(design.prior, design.sigma_v, design.sigma_iota)[1].v_from_deviate(xi)


def analysis_prior_of(design: Design) -> Prior | PriorTable:
    """The prior the design's events are analysed with (a `PriorTable`: by redshift bin)."""
    if design.analysis_prior is not None:
        return design.analysis_prior
    return priors_from(design.prior, design.sigma_v, design.sigma_iota)[0]


class Forecast(eqx.Module):
    """Lambda-CDM errors of a catalog of `n_events` detected sirens, and what led to them."""

    sigma_H0_over_H0: Array
    sigma_Om: Array
    detected_fraction: Array
    """Expected fraction of sources detected: mean selection weight (the acceptance rate)."""
    n_sources_needed: Array
    """Sources to draw for `n_events` detections: n_events / detected_fraction."""
    mean_sigma_dl_over_dl: Array
    """Selection-weighted mean instrumental sigma_dL/d_L."""
    mean_sigma_tot_over_dl: Array
    """Selection-weighted mean total (instrumental and the error budget) sigma_dL/d_L."""
    fisher: Array
    """The expected (H0, Om) Fisher matrix of the catalog."""
    n_events: Array
    """Events in the catalog: `Design.n_events`, or the expected number of bright sirens
    in `Design.observing_years`."""


class EventTerms(eqx.Module):
    """Per-source quantities of a forecast (`forecast_terms`), shape (S, n): one row per
    on/off state of the detectors (`jaxsiren.gw.duty_cycle.on_states`; S = 1, every
    detector on, without duty cycles)."""

    snr: Array
    weight: Array
    """Detection weight of the source in the state, times the state's probability."""
    sigma_inst: Array
    sigma_tot: Array
    fisher_dl_v: Array
    """(S, n, 2, 2) Fisher blocks over (d_L [Mpc], v) of the detectors on."""
    state_probability: Array
    """(S,) probability of each state (sum: 1 less the chance that every detector is off,
    a state left out: it detects nothing)."""


def _freeze_tables(net: Network) -> Network:
    """The network with its noise tables and grids cut from the gradient (data, not knobs)."""
    net = eqx.tree_at(lambda n: n.grids, net, jax.lax.stop_gradient(net.grids), is_leaf=lambda x: x is None)
    noises = tuple(jax.lax.stop_gradient(d.noise) for d in net.detectors)
    return eqx.tree_at(lambda n: tuple(d.noise for d in n.detectors), net, noises)


def forecast_terms(
    design: Design, sample: PopulationSample, tau=DEFAULT_TAU, chunk_size=DEFAULT_CHUNK, devices=None
):
    """Per-source SNR, selection weight, errors and Fisher blocks in every on/off state of
    the detectors (traceable; see `forecast`)."""
    net = _freeze_tables(design.network)
    v = inclination_of(design, sample.xi)
    ev = eqx.tree_at(lambda p: p.v, sample.params, v)
    # The on/off states with a detector on (static): with none on, nothing is detected
    # (weight 0 in the hard-cut limit), so that state adds nothing and is left out.
    masks = on_states(net)
    seen = masks.sum(-1) > 0
    masks = masks[seen]
    n_states, n = masks.shape[0], v.shape[0]
    # Traced here: fisher_matrix runs its chunk program under lax.map, rematerialised.
    if n_states == 1:
        fim = fisher_matrix(ev, net, ("dl", "v"), chunk_size=chunk_size, devices=devices)[None]
    else:  # the detectors' blocks, summed over those on in each state
        per = fisher_matrix(ev, net, ("dl", "v"), per_detector=True, chunk_size=chunk_size, devices=devices)
        fim = jnp.einsum("sd,ndij->snij", masks, per)
    prob = state_probabilities(net)[seen]
    # rho^2 = (h|h) = d_L^2 Gamma_dd exactly (d h/d d_L = -h/d_L); guarded for a zero block.
    g_dd = jnp.maximum(fim[..., 0, 0], 1e-300)
    snr = ev.dl * jnp.sqrt(g_dd)
    weight = ndtr((snr - design.snr_threshold) / tau) * prob[:, None]
    if design.counterpart is not None:
        # GW and GRB both detected (the GRB's smooth probability, in view included).
        weight = weight * detection_probability(*design.counterpart, sample.z, ev.dl, v)
    analysis = analysis_prior_of(design)
    tiled = jnp.tile(ev.dl, n_states), jnp.tile(v, n_states)
    dprior = DistancePrior.comoving(sample.cosmo) if design.method == "exact" else None
    by_bin = {}
    if isinstance(analysis, PriorTable):  # each source with its redshift bin's prior
        by_bin["prior_index"] = jnp.tile(redshift_bin(sample.z, jnp), n_states)
    err = distance_error(
        fim.reshape(-1, 2, 2), *tiled, analysis, design.method, distance_prior=dprior,
        chunk_size=chunk_size, devices=devices, **by_bin,
    )  # fmt: skip
    sigma_inst = err.sigma.reshape(n_states, n)
    sigma_tot = design.error_budget.total_at(sigma_inst, sample.z, ev.dl, sample.ddl_dz, sample.hubble)
    return EventTerms(
        snr=snr,
        weight=weight,
        sigma_inst=sigma_inst,
        sigma_tot=sigma_tot,
        fisher_dl_v=fim,
        state_probability=prob,
    )


def _forecast(design, sample, tau, chunk_size, mesh):
    t = forecast_terms(design, sample, tau, chunk_size, mesh)
    t = eqx.tree_at(lambda x: x.weight, t, t.weight * sample.importance)
    dl = sample.params.dl
    w_sum = jnp.sum(t.weight)
    safe = jnp.maximum(w_sum, 1e-300)  # no source detectable: zero information, not NaN
    jac = sample.dl_jacobian
    per_event = jac[:, :, None] * jac[:, None, :] / (t.sigma_tot**2)[..., None, None]
    frac = w_sum / t.weight.shape[-1]
    n_events = catalog_size(design, sample, frac)
    fisher = n_events * jnp.einsum("sn,snij->ij", t.weight, per_event) / safe
    det = fisher[0, 0] * fisher[1, 1] - fisher[0, 1] ** 2
    safe_det = jnp.where(det > 0, det, 1.0)
    var_h0 = jnp.where(det > 0, fisher[1, 1] / safe_det, jnp.inf)
    var_om = jnp.where(det > 0, fisher[0, 0] / safe_det, jnp.inf)
    return Forecast(
        sigma_H0_over_H0=jnp.sqrt(var_h0) / sample.cosmo.H0,
        sigma_Om=jnp.sqrt(var_om),
        detected_fraction=frac,
        n_sources_needed=n_events / jnp.maximum(frac, 1e-300),
        mean_sigma_dl_over_dl=jnp.sum(t.weight * t.sigma_inst / dl) / safe,
        mean_sigma_tot_over_dl=jnp.sum(t.weight * t.sigma_tot / dl) / safe,
        fisher=fisher,
        n_events=jnp.asarray(n_events, dtype=float),
    )


def catalog_size(design: Design, sample: PopulationSample, detected_fraction):
    """N: `design.n_events`, or with `observing_years` the expected bright sirens in that
    time, R0 x (mergers per yr per unit R0) x T x detected fraction (the smooth GW
    selection, the duty cycles' expectation and, with a counterpart model, the GRB's
    detection probability, all inside it) x `counterpart_fraction` (required without a
    model; with one, a further factor such as the chance of a host redshift)."""
    if design.observing_years is None:
        return design.n_events
    n = design.local_rate * sample.mergers_per_yr_per_local_rate * design.observing_years * detected_fraction
    return n if design.counterpart_fraction is None else n * design.counterpart_fraction


_forecast_jit = jit(_forecast)


def forecast(
    design: Design,
    sample: PopulationSample,
    *,
    tau=DEFAULT_TAU,
    chunk_size: int = DEFAULT_CHUNK,
    devices=None,
) -> Forecast:
    """sigma(H0)/H0, sigma(Om) and the detection statistics of a catalog of
    ``design.n_events`` detected sirens, as a smooth function of the design.

    See the module docstring for the estimator. `tau` is the width of the smooth SNR
    selection (tau -> 0: the hard cut). Differentiable in `design` (and `tau`) with
    `jax.grad`; compiled once per network structure and sample size (float leaves become
    traced inputs, so new values reuse the program). `devices` (default: every device JAX
    sees) shards the sources over devices (`jax.shard_map` inside the traced program, so
    gradients are sharded too); the forecast is the same on any number of them.
    """
    require_x64("jaxsiren.forecast")
    design, tau = as_traced((design, tau))
    return _forecast_jit(design, sample, tau, int(chunk_size), event_mesh(devices))


GRADIENT_FIELDS = ("sigma_H0_over_H0", "sigma_Om", "detected_fraction", "n_sources_needed",
                   "mean_sigma_dl_over_dl", "mean_sigma_tot_over_dl", "n_events")  # fmt: skip
"""The scalar fields of `Forecast` that `forecast_gradient` differentiates."""


def _forecast_gradient(design, sample, tau, chunk_size, mesh, chosen):
    # `chosen` (bool, one per GRADIENT_FIELDS) is an input, not a static choice: every field
    # shares one program. The unchosen fields get a zero cotangent through `where` (no
    # 0 * inf, even where a field is infinite), so the gradient is that of the chosen one.
    def value(d):
        f = _forecast(d, sample, tau, chunk_size, mesh)
        fields = jnp.stack([getattr(f, name) for name in GRADIENT_FIELDS])
        return jnp.sum(jnp.where(chosen, fields, 0.0)), f

    (_, fc), grad = jax.value_and_grad(value, has_aux=True)(design)
    return fc, grad


_forecast_gradient_jit = jit(_forecast_gradient)


def forecast_gradient(
    design: Design,
    sample: PopulationSample,
    *,
    of: str = "sigma_H0_over_H0",
    tau=DEFAULT_TAU,
    chunk_size: int = DEFAULT_CHUNK,
    devices=None,
) -> tuple[Forecast, Design]:
    """The forecast and the gradient of its field `of` with respect to every knob of the
    design (a `Design` of derivatives), as one compiled program.

    The gradient ``jax.value_and_grad(lambda d: getattr(forecast(d, sample), of))`` gives
    too (both are checked against central differences). This one compiles the forward and
    backward passes as one program, with jaxsiren's CPU compile options
    (`jaxsiren._compile`), which JAX accepts only on a top-level program, not on the
    forecast inside a caller's `jax.grad`. On a 2-core CPU the first call takes 3.1 s instead
    of 5.9 s (ET, 128 sources, 41 frequencies), or 6.2 s instead of 8.0 s and then 0.62 s
    instead of 0.75 s per gradient (ET+2CE, 4096 sources). Compiled once per network
    structure and sample size, whichever field `of` names.
    """
    require_x64("jaxsiren.forecast_gradient")
    if of not in GRADIENT_FIELDS:
        raise ValueError(f"of must be one of {GRADIENT_FIELDS}, got {of!r}")
    design, tau = as_traced((design, tau))
    chosen = np.array([name == of for name in GRADIENT_FIELDS])
    return _forecast_gradient_jit(design, sample, tau, int(chunk_size), event_mesh(devices), chosen)


__all__ = [
    "GRADIENT_FIELDS",
    "Design",
    "EventTerms",
    "Forecast",
    "PopulationSample",
    "forecast",
    "forecast_gradient",
    "forecast_terms",
    "inclination_of",
    "population_sample",
]
