"""Simulated catalogs of detected events with their d_L errors and mock distances (paper Sec. 2.4, 3).

Sources are drawn as a seeded stream (source i from ``fold_in(key, i)``), kept while the
network SNR exceeds the threshold, until exactly `n_events` are detected; the acceptance
rate is n_events over the number drawn. Each detected event gets its (d_L, v) Fisher
matrix, instrumental d_L error, 2 d_L/rho, lensing and total errors, and a mock observed
distance d_obs ~ N(d_L, sigma_tot). Detectors with a duty cycle observe each event or not,
drawn from the seed; the SNR, the Fisher matrices and the sky area use only those on. A
`Catalog` is a host-side data product (numpy); `jaxsiren.sirens.catalog_io` writes it.
"""

import dataclasses

import jax
import numpy as np

from jaxsiren._checks import require_x64
from jaxsiren._chunks import in_blocks
from jaxsiren._compile import jit
from jaxsiren.cosmology import Cosmology, hubble_parameter
from jaxsiren.gw.duty_cycle import cycled, draw_on, on_bits
from jaxsiren.gw.fisher import PAPER_PARAMETERS, fisher_matrix, marginal_fisher, waveform_parameters
from jaxsiren.gw.localisation import SKY, sky_area
from jaxsiren.gw.network import DEFAULT_CHUNK, Network, snr
from jaxsiren.gw.waveform import SPIN_TIDE_NAMES, SourceParams
from jaxsiren.sirens.conditioned_prior import RedshiftBinnedPrior
from jaxsiren.sirens.counterpart import Instrument, Jet, detection_probability
from jaxsiren.sirens.distance_errors import distance_error
from jaxsiren.sirens.error_budget import ErrorBudget, distance_derivative, sigma_dl_0, total_error
from jaxsiren.sirens.exact_posterior import DistancePrior
from jaxsiren.sirens.population import (
    DRAW_BLOCK,
    SOURCE_CHUNK,
    Population,
    Sources,
    draw_sources,
    redshift_table,
)
from jaxsiren.sirens.priors import Prior

# Column name (with unit) -> field of Catalog, in file order.
COLUMNS = {
    "index": "index",
    "z": "z",
    "dl_Mpc": "dl",
    "mc_det_Msun": "mc",
    "eta": "eta",
    "theta_rad": "theta",
    "phi_rad": "phi",
    "psi_rad": "psi",
    "v": "v",
    "tc_s": "tc",
    "phic_rad": "phic",
    "snr": "snr",
    "fisher_dl_dl_per_Mpc2": "fisher_dl_dl",
    "fisher_dl_v_per_Mpc": "fisher_dl_v",
    "fisher_v_v": "fisher_v_v",
    "sigma_inst_Mpc": "sigma_inst",
    "bias_Mpc": "bias",
    "sigma_0_Mpc": "sigma_0",
    "sigma_lens_Mpc": "sigma_lens",
    "sigma_pv_Mpc": "sigma_pv",
    "sigma_redshift_Mpc": "sigma_redshift",
    "sigma_tot_Mpc": "sigma_tot",
    "d_obs_Mpc": "d_obs",
    "detectors_on": "detectors_on",
}
OPTIONAL_COLUMNS = ("sigma_pv_Mpc", "sigma_redshift_Mpc", "detectors_on")
"""Columns a catalog written before the error budget and duty cycles lacks: read as zeros
(its budget was the paper's, lensing alone) and `ALL_ON` (every detector observed)."""
SKY_COLUMN = "omega90_deg2"
"""The sky-area column, present only in catalogs simulated with ``sky_areas=True``."""
SKY_CL = 0.9
SPIN_TIDE_COLUMNS = SPIN_TIDE_NAMES
"""Aligned spins and tidal deformabilities (dimensionless), present only in catalogs whose
population draws them (`Population.spin_max`, `lambda_14`)."""
FORMAT = "jaxsiren-catalog-1"


@dataclasses.dataclass(frozen=True, eq=False)
class Catalog:
    """A detected catalog: per-event arrays of shape (N,) and its metadata."""

    index: np.ndarray
    """Position of the event in the seeded source stream."""
    z: np.ndarray
    dl: np.ndarray
    """True luminosity distance [Mpc]."""
    mc: np.ndarray
    """Detector-frame chirp mass [Msun]."""
    eta: np.ndarray
    theta: np.ndarray
    phi: np.ndarray
    psi: np.ndarray
    v: np.ndarray
    tc: np.ndarray
    phic: np.ndarray
    snr: np.ndarray
    fisher_dl_dl: np.ndarray
    fisher_dl_v: np.ndarray
    fisher_v_v: np.ndarray
    sigma_inst: np.ndarray
    """Instrumental d_L error with the prior [Mpc]."""
    bias: np.ndarray
    """Shift of the posterior mean of d_L [Mpc] (recorded, not applied to d_obs)."""
    sigma_0: np.ndarray
    """2 d_L/rho [Mpc]."""
    sigma_lens: np.ndarray
    """Weak-lensing error [Mpc] (`jaxsiren.sirens.error_budget.lensing_error`)."""
    sigma_pv: np.ndarray
    """Peculiar-velocity error [Mpc] (0 in the paper's budget)."""
    sigma_redshift: np.ndarray
    """Error from the host redshift's own error [Mpc] (0 in the paper's budget)."""
    sigma_tot: np.ndarray
    """sigma_inst, sigma_lens, sigma_pv and sigma_redshift in quadrature [Mpc]."""
    d_obs: np.ndarray
    """Mock observed distance ~ N(d_L, sigma_tot) [Mpc]."""
    detectors_on: np.ndarray
    """Which detectors observed each event: bit I set for detector I (`on_bits`; `ALL_ON`,
    -1, where all did: always so without duty cycles)."""
    n_drawn: int
    """Sources drawn to detect these events."""
    metadata: dict = dataclasses.field(default_factory=dict)
    omega90: np.ndarray | None = None
    """90% sky area [deg^2] from the GW signal alone (`sky_area` of the full Fisher matrix
    of the detectors on, the nuisance priors but the sky's); None unless asked for."""

    chi1: np.ndarray | None = None
    """Aligned spins and tidal deformabilities of the events (`SPIN_TIDE_COLUMNS`); None
    where the population draws none (their value is then 0)."""
    chi2: np.ndarray | None = None
    lambda1: np.ndarray | None = None
    lambda2: np.ndarray | None = None

    def columns(self) -> dict[str, np.ndarray]:
        """Every column by file name (units in the name), the sky area's, spins' and tides'
        if present."""
        cols = {name: getattr(self, field) for name, field in COLUMNS.items()}
        cols.update((name, x) for name, x in self.spins_tides().items())
        return cols if self.omega90 is None else {**cols, SKY_COLUMN: self.omega90}

    def spins_tides(self) -> dict[str, np.ndarray]:
        """The spin and tide columns the catalog has, by name."""
        return {f: getattr(self, f) for f in SPIN_TIDE_COLUMNS if getattr(self, f) is not None}

    def __len__(self) -> int:
        return int(self.z.shape[0])

    @property
    def acceptance_rate(self) -> float:
        """Detected over drawn (the paper's "rate of acceptance")."""
        return len(self) / self.n_drawn

    @property
    def fisher(self) -> np.ndarray:
        """(N, 2, 2) Fisher matrices over (d_L [Mpc], v)."""
        return np.stack(
            [
                np.stack([self.fisher_dl_dl, self.fisher_dl_v], -1),
                np.stack([self.fisher_dl_v, self.fisher_v_v], -1),
            ],
            -2,
        )

    @property
    def params(self) -> SourceParams:
        """The events' source parameters (numpy arrays), for the Fisher and SNR functions."""
        return SourceParams(**{f: getattr(self, f) for f in SourceParams.__dataclass_fields__})

    def snr_stats(self) -> tuple[float, float]:
        """(mean, standard deviation) of the detected SNRs."""
        return float(np.mean(self.snr)), float(np.std(self.snr))

    def subset(self, idx) -> "Catalog":
        """The events at `idx` (n_drawn and metadata unchanged)."""
        arrays = {f: getattr(self, f)[idx] for f in COLUMNS.values()}
        sky = None if self.omega90 is None else self.omega90[idx]
        extra = {f: x[idx] for f, x in self.spins_tides().items()}
        return Catalog(**arrays, n_drawn=self.n_drawn, metadata=self.metadata, omega90=sky, **extra)


def _grb_detected(key, idx: np.ndarray, src: Sources, jet: Jet, inst: Instrument) -> np.ndarray:
    """Bernoulli draws (one key per source index) of each source's GRB detection, bool.

    Run in blocks of `DRAW_BLOCK` sources, the last padded with copies of the last source,
    like the draws themselves: every batch size of a catalog (256, then multiples of 4,096)
    runs one compiled program, not one per size (its band integral is ~0.8 s to compile).
    """
    return in_blocks(lambda b: _grb_block(key, *b, jet, inst), (idx, src), DRAW_BLOCK)


@jit
def _grb_block(key, idx, src, jet: Jet, inst: Instrument):
    p = detection_probability(jet, inst, src.z, src.params.dl, src.params.v)
    u = jax.vmap(lambda i: jax.random.uniform(jax.random.fold_in(key, i)))(idx)
    return u < p


MAX_BATCH = 4096
"""Default largest batch of sources `simulate_catalog` draws at once."""
MAX_BATCH_COUNTERPART = 16384
"""The same when a GRB must be detected too: ~2e-4 of sources are kept and only those
with a GRB pay for an SNR, so a batch costs its draws (16,384 sources: ~1.5 MB); larger
batches cut the per-batch overhead of the ~5x10^5 draws a 100-event catalog needs
(B-jet-gbm, warm: 2.9 s against 3.0 s at 4,096, drawn in `DRAW_BLOCK`s)."""


def next_batch(remaining: int, n_kept: int, drawn: int, largest: int) -> int:
    """How many sources to draw next for `remaining` more detections: 1.25 times what the
    detection fraction seen so far needs (taken as 1 before the first batch, and as at
    least 1 detection once drawing has started), as 256 if that holds it, else rounded
    up to whole `DRAW_BLOCK`s, and at most `largest`. Small catalogs then cost a few
    hundred SNRs, not `largest`; the catalog itself does not depend on the batches
    (sources are a seeded stream)."""
    rate = 1.0 if drawn == 0 else max(n_kept, 1) / drawn
    need = 1.25 * remaining / rate
    size = SOURCE_CHUNK if need <= SOURCE_CHUNK else DRAW_BLOCK * int(np.ceil(need / DRAW_BLOCK))
    return int(min(size, largest))


def _draw_batch(key, idx: np.ndarray, table, population, inclination, cosmo) -> Sources:
    """Sources number `idx` (host arrays)."""
    return jax.tree.map(np.asarray, draw_sources(key, idx, table, population, inclination, cosmo))


def simulate_catalog(
    key,
    *,
    network: Network,
    population: Population,
    prior: Prior | RedshiftBinnedPrior,
    cosmo: Cosmology,
    snr_threshold: float,
    n_events: int = 1000,
    inclination: Prior | None = None,
    method: str = "posterior",
    batch_size: int | None = None,
    max_draws: int = 50_000_000,
    metadata: dict | None = None,
    progress=None,
    counterpart: tuple[Jet, Instrument] | None = None,
    nuisance_prior: dict[str, float] | None = None,
    error_budget: ErrorBudget | None = None,
    sky_areas: bool = False,
    devices=None,
) -> Catalog:
    """Draw sources until exactly `n_events` pass `snr_threshold`; errors and mock data for each.

    `prior` is the counterpart's prior used in the analysis (a `RedshiftBinnedPrior`:
    each event with its redshift's, `inclination` then required), and `method` how the d_L
    error follows (`distance_error`; "exact" with a d_L prior uniform in comoving volume
    of `cosmo`); `inclination` the
    distribution the true v is drawn from (default: `prior`). The catalog depends on the
    key only: any `batch_size` (a multiple of 256; default `MAX_BATCH`, or
    `MAX_BATCH_COUNTERPART` with a counterpart) gives it bit for bit. Batches grow from a
    few hundred sources to `batch_size` as the detection fraction becomes known
    (`next_batch`). `progress`, if given, is called with (n_detected, n_drawn) after
    every batch.

    `counterpart` = (jet, instrument): a source is kept only if its GRB is also detected,
    a Bernoulli draw with `detection_probability` (in view included) per source; draw
    the true v isotropically (`inclination=FlatPrior()`) and analyse with the prior the
    jet implies for GRB-selected events at each one's redshift
    (`joint_rates(...).prior_by_z`). `nuisance_prior`: None is the paper's Fisher ((d_L,
    v), every other parameter known); a dict marginalises the full 9x9 Fisher onto (d_L,
    v) with those Gaussian prior widths (`marginal_fisher`; 0 = known, absent or inf =
    free). The metadata records both. `error_budget` (default: the
    paper's, lensing alone) adds its terms to each event's sigma_tot, and so to d_obs.

    Detectors with a `duty_cycle` observe each source independently, drawn from the key
    (`jaxsiren.gw.duty_cycle.draw_on`); the SNR, the Fisher matrix and the sky area use
    those on (`detectors_on`). ``sky_areas=True`` adds each event's 90% sky area from
    the full Fisher matrix (`omega90`; the nuisance priors but the sky's apply), which
    costs a 9x9 Fisher matrix per event: about 20x the paper's (d_L, v) block.

    `devices` (default: every device JAX sees, under `jax.distributed` every process's)
    shards each batch's SNRs and the Fisher matrices over devices; the catalog is the
    same bit for bit on any number of devices or processes.
    """
    require_x64("jaxsiren.simulate_catalog")
    if n_events < 1:
        raise ValueError(f"n_events must be >= 1, got {n_events}")
    if batch_size is None:
        batch_size = MAX_BATCH if counterpart is None else MAX_BATCH_COUNTERPART
    if batch_size < 1 or batch_size % SOURCE_CHUNK or batch_size % DEFAULT_CHUNK:
        raise ValueError(
            f"batch_size must be a positive multiple of {max(SOURCE_CHUNK, DEFAULT_CHUNK)}, got {batch_size}"
        )
    if not snr_threshold > 0:
        raise ValueError(f"snr_threshold must be > 0, got {snr_threshold}")
    if inclination is None:
        if isinstance(prior, RedshiftBinnedPrior):
            raise ValueError("inclination: with a RedshiftBinnedPrior, give the distribution v is drawn from")
        inclination = prior
    key_src, key_obs = jax.random.fold_in(key, 0), jax.random.fold_in(key, 1)
    key_grb, key_duty = jax.random.fold_in(key, 2), jax.random.fold_in(key, 3)
    duty = bool(cycled(network))
    table = redshift_table(cosmo, population)
    kept, drawn = [], 0
    n_kept = 0
    while n_kept < n_events:
        if drawn >= max_draws:
            raise RuntimeError(f"only {n_kept} of {n_events} events detected in {drawn} draws (max_draws)")
        size = next_batch(n_events - n_kept, n_kept, drawn, batch_size)
        idx = np.arange(drawn, drawn + size)
        src = _draw_batch(key_src, idx, table, population, inclination, cosmo)
        on = draw_on(key_duty, idx, network) if duty else np.ones((size, network.n_det), dtype=bool)
        if counterpart is None:
            rho = _observed_snr(src.params, network, on if duty else None, devices)
            hit = np.nonzero(rho > snr_threshold)[0]
        else:
            # The GRB first: it is cheap and rare (2.1e-4 of all mergers for the power-law
            # jet and Fermi-GBM, B-jet-gbm seed 0), so only sources with a detected GRB
            # pay for an SNR.
            grb = np.nonzero(_grb_detected(key_grb, idx, src, *counterpart))[0]
            rho = np.zeros(size)
            if grb.size:
                rho[grb] = _observed_snr(_take(src.params, grb), network, on[grb] if duty else None, devices)
            hit = grb[rho[grb] > snr_threshold]
        kept.append((idx[hit], _take(src, hit), rho[hit], on[hit]))
        n_kept += hit.size
        drawn += size
        if progress is not None:
            progress(min(n_kept, n_events), drawn)
    index, src, rho, on = (
        jax.tree.map(lambda *xs: np.concatenate(xs)[:n_events], *k) for k in zip(*kept, strict=True)
    )
    n_drawn = int(index[-1]) + 1
    params = src.params  # host arrays: the batched entry points reshape them with numpy
    observed = on if duty else None
    full = None
    every = waveform_parameters(network)  # the nine, and the spins and tides the waveform reads
    if nuisance_prior is not None or sky_areas:
        full = _observed_fisher(params, network, every, observed, devices)
    if nuisance_prior is None:
        fim = _observed_fisher(params, network, PAPER_PARAMETERS, observed, devices)
    else:
        fim = marginal_fisher(full, every, PAPER_PARAMETERS, nuisance_prior).fim
    omega90 = None
    if sky_areas:
        sky_prior = {k: w for k, w in (nuisance_prior or {}).items() if k not in SKY}
        omega90 = np.asarray(sky_area(full, params, every, sky_prior, SKY_CL))
    # Method "exact": the d_L prior of the exact posterior is uniform in comoving volume and
    # source-frame time of the catalog's cosmology (our assumption: the analyst's prior,
    # not the population's own redshift distribution).
    dprior = DistancePrior.comoving(cosmo) if method == "exact" else None
    kw = dict(distance_prior=dprior, devices=devices)
    if isinstance(prior, RedshiftBinnedPrior):  # each event with its redshift's prior
        err = prior.distance_error(fim, params.dl, params.v, src.z, method, **kw)
    else:
        err = distance_error(fim, params.dl, params.v, prior, method, **kw)
    budget = ErrorBudget() if error_budget is None else error_budget
    sigma_0, s_lens, s_pv, s_z, s_tot, d_obs = _observe(
        key_obs, index, src.z, params.dl, np.asarray(err.sigma), rho, cosmo, budget
    )
    fim = np.asarray(fim)
    return Catalog(
        index=index,
        z=np.asarray(src.z),
        **{
            f: np.asarray(getattr(src.params, f))
            for f in ("dl", "mc", "eta", "theta", "phi", "psi", "v", "tc", "phic")
        },
        snr=rho,
        fisher_dl_dl=fim[:, 0, 0],
        fisher_dl_v=fim[:, 0, 1],
        fisher_v_v=fim[:, 1, 1],
        sigma_inst=np.asarray(err.sigma),
        bias=np.asarray(err.bias),
        sigma_0=sigma_0,
        sigma_lens=s_lens,
        sigma_pv=s_pv,
        sigma_redshift=s_z,
        sigma_tot=s_tot,
        d_obs=d_obs,
        detectors_on=on_bits(on),
        n_drawn=n_drawn,
        metadata={
            "format": FORMAT,
            "fisher": "paper" if nuisance_prior is None else "marginalised",
            "nuisance_prior": None if nuisance_prior is None else dict(nuisance_prior),
            "counterpart": None if counterpart is None else [counterpart[0].profile, counterpart[1].name],
            "error_budget": budget_metadata(budget),
            "duty_cycles": [None if d.duty_cycle is None else float(d.duty_cycle) for d in network.detectors],
            "sky_areas": bool(sky_areas),
            **(metadata or {}),
        },
        omega90=omega90,
        **{f: np.asarray(getattr(params, f)) for f in SPIN_TIDE_COLUMNS if getattr(params, f) is not None},
    )


def _take(tree, idx):
    """The rows `idx` of every host array of `tree`."""
    return jax.tree.map(lambda x: np.asarray(x)[idx], tree)


def _observed_snr(params, network: Network, on, devices) -> np.ndarray:
    """Network SNR of each source from the detectors `on` ((n, n_det) booleans; None: all)."""
    if on is None:
        return np.asarray(snr(params, network, devices=devices))
    rho = np.asarray(snr(params, network, per_detector=True, devices=devices))
    return np.sqrt(np.sum(np.where(on, rho**2, 0.0), axis=-1))


def _observed_fisher(params, network: Network, wrt, on, devices):
    """Fisher matrices over `wrt` from the detectors `on` (None: all, the network's own)."""
    if on is None:
        return fisher_matrix(params, network, wrt, devices=devices)
    per = np.asarray(fisher_matrix(params, network, wrt, per_detector=True, devices=devices))
    return np.einsum("nd,ndij->nij", on.astype(float), per)


OBSERVE_BLOCK = 1024
"""Events per call of the program that gives a catalog its errors and mock distances: any
catalog size (padded to whole blocks) runs the one compiled program."""


def budget_metadata(budget: ErrorBudget) -> dict:
    """An error budget's settings as plain numbers, for a catalog's metadata."""
    fields = ("v_pec_km_s", "sigma_z", "sigma_z0_phot", "delensing")
    return {**{f: float(getattr(budget, f)) for f in fields}, "form": budget.form}


def _observe(key, index, z, dl, sigma_inst, rho, cosmo, budget) -> list[np.ndarray]:
    """(2 d_L/rho, sigma_lens, sigma_pv, sigma_redshift, sigma_tot, d_obs) [Mpc] of the
    events numbered `index` (host arrays) under `budget` and the fiducial `cosmo`, with
    d_obs ~ N(d_L, sigma_tot) from each event's own key fold_in(key, i)."""
    # Padded with copies of the last event (`in_blocks`): no NaN there.
    batch = (index, z, dl, sigma_inst, rho)
    return list(in_blocks(lambda b: _observe_block(key, *b, cosmo, budget), batch, OBSERVE_BLOCK))


@jit
def _observe_block(key, index, z, dl, sigma_inst, rho, cosmo, budget: ErrorBudget):
    e = budget.errors_at(z, dl, distance_derivative(cosmo, z), hubble_parameter(cosmo, z))
    s_tot = total_error(sigma_inst, e.lensing, e.peculiar_velocity, e.redshift)
    noise = jax.vmap(lambda i: jax.random.normal(jax.random.fold_in(key, i)))(index)
    return sigma_dl_0(dl, rho), e.lensing, e.peculiar_velocity, e.redshift, s_tot, dl + s_tot * noise
