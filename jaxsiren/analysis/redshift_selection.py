r"""The selection term of a GW + GRB-selected siren sample: p(z | detected, cosmology).

A catalog keeps a merger when its GW SNR passes the threshold and its burst triggers the
instrument, both set by the source's true parameters (`simulate_catalog`, as in the
paper). The likelihood of such a sample, its redshifts included, is (Mandel, Farr & Gair
2019, MNRAS 486, 1086, Eq. 7, with detection a function of the parameters)

$$ \prod_n \frac{p_{pop}(z_n)\, P_{det}(z_n; \theta)}{\alpha(\theta)}
   \int dv\; p(v \mid z_n, {\rm det})\; \mathcal L_n(d_L(z_n; \theta), v), \qquad
   \alpha(\theta) = \int dz\, p_{pop}(z)\, P_{det}(z; \theta), $$

with $P_{det}(z;\theta)$ the fraction of mergers at z that GW and GRB both detect. The
integral is the distance likelihood `jaxsiren.analysis.inference` has always had (the
prior on v the redshift-conditioned one, `jaxsiren.sirens.conditioned_prior`); the first
factor, $p(z_n \mid {\rm det}, \theta)$, is the selection term built here, the H0 and
Om information in how far the sample reaches. Its normalisation $\alpha$ alone (the form
for a sample selected on the data, Mandel et al. Eq. 8) would be wrong for a sample
selected on the parameters: the numerator $P_{det}(z_n)$ belongs to it (a test shows
the normalisation alone biased).

At fixed z only d_L depends on the cosmology, and both detections depend on the
cosmology only through it: the GW SNR is exactly $\propto 1/d_L$ (the phase depends on
the redshifted masses, set by z), the burst's peak flux $\propto 1/d_L^2$ (its
k-correction set by z). So with $r = d_L(z; \theta_{fid})/d_L(z; \theta)$,
$P_{det}(z; \theta) = g(z, r)$ for one function g, tabulated once at the fiducial
cosmology (`redshift_selection`): on `n_z` redshifts in ln z, the same `n_per_z`
mergers placed at each (masses redshifted, d_L the fiducial one), the inclination
integrated on a grid, g and its exact slope in ln r on a grid of ln r. A cosmology then
costs a cubic Hermite interpolation in ln r (linear in ln z between nodes for ln g) and
the distances of the nodes.

Assumptions of ours, labelled: ln R_m(z), the merger rate (its cosmology enters through
the time-delay-to-redshift map: 2% in the rate for 20% in H0), is linearised in the
cosmological parameters about the fiducial, so the score there is exact (a NUTS step
would otherwise pay 12 ms for the rate's 4,096-node time table); dV_C/dz is computed from
the same d_L. The GW
selection is the smooth $\Phi((\rho - \rho_{th})/\tau)$ of `jaxsiren.study.design`,
with `HARD_CUT_TAU` by default: the catalogs cut on the optimal SNR.
"""

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.scipy.special import ndtr

from jaxsiren._checks import check_range, require_x64
from jaxsiren._chunks import as_traced
from jaxsiren._compile import jit
from jaxsiren._quadrature import isotropic_inclination_rule
from jaxsiren.analysis.inference import DistanceModel, cosmology_values, distance_model, with_values
from jaxsiren.analysis.selection import observing_states, snr_quadratic
from jaxsiren.constants import C_KM_S
from jaxsiren.cosmology import Cosmology, luminosity_distance
from jaxsiren.gw.duty_cycle import cycled
from jaxsiren.gw.network import Network
from jaxsiren.sirens.counterpart import Instrument, Jet, detection_probability
from jaxsiren.sirens.population import Population, draw_sources, merger_rate, redshift_table
from jaxsiren.sirens.priors import FlatPrior

HARD_CUT_TAU = 0.05
"""Width of the smooth GW selection in SNR units: the catalogs' hard cut rho > rho_th to
within 0.05 in SNR (0.4% of the threshold 12), smooth for the gradients (our choice)."""
LOG_FLOOR = np.log(1e-300)
"""ln P_det is floored here: where nothing is detected, a finite, flat selection term."""
Z_MIN = 1e-3
"""Lowest redshift node: the population below it is ~1e-9 of the total (p ~ z^2)."""
LN_R_RANGE = (-1.5, 1.5)
"""Range of ln r = ln[d_L(z; fiducial)/d_L(z; theta)] tabulated: H0 from 0.22 to 4.5 times
the fiducial at fixed Om, and Om over (0.01, 0.99) within the prior box of H0 to z = 3;
beyond it g is held at the edge value (a flat selection term, never NaN)."""


class RedshiftSelection(eqx.Module):
    """P_det(z; theta) = g(z, r) tabulated (module docstring) and the selection term
    ln p(z | detected, theta) of events (`log_likelihood`) and its Fisher matrix."""

    fiducial: Cosmology
    ln_z: jax.Array
    """(K,) ln-redshift nodes, uniform from ln Z_MIN to ln z_max."""
    weights: jax.Array
    """(K,) trapezoid weights of dz at the nodes (z d ln z)."""
    ln_rate: jax.Array
    """(K,) ln[R_m(z)/(1+z)] at the nodes (fiducial cosmology, any normalisation)."""
    rate_slopes: jax.Array
    """(K, P) d ln R_m / d (the fiducial's fields `rate_params`) at the nodes."""
    log_g: jax.Array
    """(K, J) ln P_det at the nodes and ln r = `ln_r0` + j `step` (floored at ln 1e-300)."""
    dlog_g: jax.Array
    """(K, J) d ln P_det / d ln r there (exact: forward-mode through the tabulation)."""
    nodes: DistanceModel
    """d_L at the redshift nodes for any cosmology."""
    dl_fid: jax.Array
    """(K,) d_L of the nodes at the fiducial cosmology [Mpc]."""
    population: Population = eqx.field(static=True)
    rate_params: tuple[str, ...] = eqx.field(static=True)
    ln_r0: float = eqx.field(static=True)
    step: float = eqx.field(static=True)

    def detection_probability(self, k, t, ln_r) -> jax.Array:
        """P_det at ln z = (1 - t) ln_z[k] + t ln_z[k + 1] and ln r (arrays alike): ln P_det
        cubic Hermite in ln r (it spans decades where the burst is faint), linear in ln z."""
        n_r = self.log_g.shape[1]
        x = jnp.clip((ln_r - self.ln_r0) / self.step, 0.0, n_r - 1.0 - 1e-9)
        j = jnp.floor(x).astype(int)
        s = x - j

        def at(row):
            y0, y1 = self.log_g[row, j], self.log_g[row, j + 1]
            d0, d1 = self.dlog_g[row, j] * self.step, self.dlog_g[row, j + 1] * self.step
            y = (2 * s**3 - 3 * s**2 + 1) * y0 + (s**3 - 2 * s**2 + s) * d0
            return y + (-2 * s**3 + 3 * s**2) * y1 + (s**3 - s**2) * d1

        log_p = (1.0 - t) * at(k) + t * at(jnp.minimum(k + 1, self.log_g.shape[0] - 1))
        return jnp.exp(jnp.clip(log_p, LOG_FLOOR, 0.0))

    def _density(self, cosmo, z, dl, ln_rate, slopes):
        """R_m(z)/(1+z) dV_C/dz [Mpc^3 per unit z, rate units] from d_L [Mpc] at z."""
        shift = cosmology_values(cosmo, self.rate_params) - cosmology_values(self.fiducial, self.rate_params)
        dc = dl / (1.0 + z)
        return jnp.exp(ln_rate + slopes @ shift) * 4.0 * jnp.pi * (C_KM_S / cosmo.H0) * dc**2 / cosmo.efunc(z)

    def _log_integrals(self, cosmo: Cosmology):
        """(ln int p_pop dz, ln int p_pop P_det dz) on the nodes, p_pop unnormalised."""
        z = jnp.exp(self.ln_z)
        dl = self.nodes(cosmo)
        k = jnp.arange(z.shape[0])
        p = self.detection_probability(k, jnp.zeros_like(z), jnp.log(self.dl_fid / dl))
        dens = self._density(cosmo, z, dl, self.ln_rate, self.rate_slopes) * self.weights
        return jnp.log(jnp.sum(dens)), jnp.log(jnp.sum(dens * p))

    def log_alpha(self, cosmo: Cosmology) -> jax.Array:
        """ln alpha: ln of the fraction of mergers on (0, z_max) that GW and GRB both detect."""
        all_, detected = self._log_integrals(cosmo)
        return detected - all_

    def events(self, z) -> "SelectedRedshifts":
        """The data `log_likelihood` needs of events at redshifts `z` (in (Z_MIN, z_max])."""
        z = np.asarray(z, dtype=float)
        if z.ndim != 1 or z.size == 0 or not np.all((z > Z_MIN) & (z <= self.population.z_max)):
            raise ValueError(f"z: events' redshifts must be in ({Z_MIN}, {self.population.z_max}]")
        ln_z = np.asarray(self.ln_z)
        u = (np.log(z) - ln_z[0]) / (ln_z[1] - ln_z[0])
        k = np.clip(np.floor(u).astype(int), 0, ln_z.size - 2)
        ln_rate, slopes = _log_rate(self.fiducial, self.population, self.rate_params, z)
        return SelectedRedshifts(
            z=jnp.asarray(z),
            k=jnp.asarray(k),
            t=jnp.asarray(np.clip(u - k, 0.0, 1.0)),
            ln_rate=ln_rate,
            rate_slopes=slopes,
            dl_fid=jnp.asarray(luminosity_distance(self.fiducial, z)),
        )

    def log_likelihood(self, cosmo: Cosmology, events: "SelectedRedshifts", dl=None) -> jax.Array:
        """sum_n ln p(z_n | detected, cosmo) of `events` (`events`); `dl`: their d_L at
        `cosmo` [Mpc] if the caller has it (else computed). Normalised in z on (0, z_max)."""
        dl = luminosity_distance(cosmo, events.z) if dl is None else dl
        p = self.detection_probability(events.k, events.t, jnp.log(events.dl_fid / dl))
        dens = self._density(cosmo, events.z, dl, events.ln_rate, events.rate_slopes)
        log_num = jnp.log(jnp.maximum(dens, 1e-300)) + jnp.log(p)
        return jnp.sum(log_num) - log_num.shape[0] * self._log_integrals(cosmo)[1]

    def fisher(self, cosmo: Cosmology, params=("H0", "Om"), n_events: int = 1) -> jax.Array:
        """Expected Fisher matrix of the redshifts of `n_events` detected events,
        n int p(z | det) d_i ln p d_j ln p dz, on the nodes (jacfwd in `params`)."""
        return _selection_fisher(self, as_traced(cosmo), tuple(params)) * n_events


class SelectedRedshifts(eqx.Module):
    """Events' redshifts with what `RedshiftSelection.log_likelihood` precomputes of them."""

    z: jax.Array
    k: jax.Array
    t: jax.Array
    ln_rate: jax.Array
    rate_slopes: jax.Array
    dl_fid: jax.Array


@jit
def _log_rate(cosmo, population, names, z):
    """ln[R_m(z)/(1+z)] at `cosmo` and its gradient in the fields `names`, (n,) and (n, P)."""
    z = jnp.asarray(z)

    def f(values):
        return jnp.log(merger_rate(with_values(cosmo, names, values), population, z) / (1.0 + z))

    x0 = cosmology_values(cosmo, names)
    return f(x0), jax.jacfwd(f)(x0)


@jit
def _selection_fisher(sel: RedshiftSelection, cosmo, names):
    z = jnp.exp(sel.ln_z)
    k = jnp.arange(z.shape[0])

    def log_p(values):  # ln p(z_k | det) at the nodes
        c = with_values(cosmo, names, values)
        dl = sel.nodes(c)
        p = sel.detection_probability(k, jnp.zeros_like(z), jnp.log(sel.dl_fid / dl))
        dens = sel._density(c, z, dl, sel.ln_rate, sel.rate_slopes)
        return jnp.log(jnp.maximum(dens, 1e-300)) + jnp.log(p) - sel._log_integrals(c)[1]

    x0 = cosmology_values(cosmo, names)
    score = jax.jacfwd(log_p)(x0)  # (K, k)
    mass = jnp.exp(log_p(x0)) * sel.weights  # p(z_k | det) dz
    return jnp.einsum("n,ni,nj->ij", mass / jnp.sum(mass), score, score)


@dataclasses.dataclass(frozen=True)
class _Grid:
    n_z: int
    n_per_z: int
    n_iota: int
    n_r: int


def redshift_selection(
    key,
    *,
    network: Network,
    cosmo: Cosmology,
    population: Population,
    jet: Jet,
    instrument: Instrument,
    snr_threshold: float,
    tau: float = HARD_CUT_TAU,
    n_z: int = 128,
    n_per_z: int = 256,
    n_iota: int = 257,
    n_r: int = 121,
) -> RedshiftSelection:
    """Tabulate P_det(z; theta) of GW (`network`, `snr_threshold`) and GRB (`jet`,
    `instrument`) selection at the fiducial `cosmo` (module docstring).

    `n_per_z` mergers (masses, sky, polarisation, time; drawn from `population` with
    `key`) are placed at each of `n_z` redshifts; the inclination is integrated on
    `n_iota` nodes of [0, pi/2] (isotropic; the burst's core of ~2 deg spans ~6) and ln r
    on `n_r` nodes of `LN_R_RANGE`. Detectors' duty cycles enter as the on/off states'
    expectation. One pass over n_z x n_per_z strains, then n_z x n_r x n_per_z x n_iota
    selection weights and their slopes (1.0e9 by default: 19 s on 2 cores,
    benchmarks/bench_selection.py)."""
    require_x64("jaxsiren.redshift_selection")
    check_range("snr_threshold", snr_threshold, 0.0, np.inf, lo_open=True, hi_open=True)
    check_range("tau", tau, 0.0, 10.0, lo_open=True)
    grid = _Grid(int(n_z), int(n_per_z), int(n_iota), int(n_r))
    for name, n, lo in (("n_z", grid.n_z, 8), ("n_per_z", grid.n_per_z, 16), ("n_iota", grid.n_iota, 17),
                        ("n_r", grid.n_r, 9)):  # fmt: skip
        if n < lo:
            raise ValueError(f"{name} must be >= {lo}, got {n}")
    src = draw_sources(key, jnp.arange(grid.n_per_z), redshift_table(cosmo, population), population,
                       FlatPrior(), cosmo)  # fmt: skip
    params = jax.tree.map(np.asarray, src.params)
    mc_source = params.mc / (1.0 + np.asarray(src.z))
    ln_z = np.linspace(np.log(Z_MIN), np.log(population.z_max), grid.n_z)
    z = np.exp(ln_z)
    dl_fid = np.asarray(luminosity_distance(cosmo, z))
    # Every merger at every node: the redshifted chirp mass and the fiducial distance.
    placed = jax.tree.map(lambda x: np.tile(np.broadcast_to(x, (grid.n_per_z,)), grid.n_z), params)
    placed = dataclasses.replace(
        placed, mc=np.outer(1.0 + z, mc_source).ravel(), dl=np.repeat(dl_fid, grid.n_per_z)
    )
    quad, prob = observing_states(network, snr_quadratic(placed, network, per_detector=bool(cycled(network))))
    a, b = (np.asarray(x).reshape(-1, grid.n_z, grid.n_per_z) for x in quad)
    iota, w_iota = isotropic_inclination_rule(grid.n_iota)
    ln_r = np.linspace(*LN_R_RANGE, grid.n_r)
    g, dg = (np.asarray(x) for x in _tabulate(
        *as_traced((jet, instrument)), jnp.asarray(z), jnp.asarray(dl_fid), jnp.asarray(np.moveaxis(a, 1, 0)),
        jnp.asarray(np.moveaxis(b, 1, 0)), jnp.asarray(prob), jnp.asarray(np.cos(iota)), jnp.asarray(w_iota),
        jnp.asarray(ln_r), float(snr_threshold), float(tau),
    ))  # fmt: skip
    seen = g > 1e-300
    log_g = np.where(seen, np.log(np.where(seen, g, 1.0)), LOG_FLOOR)
    dlog_g = np.where(seen, dg / np.where(seen, g, 1.0), 0.0)
    rate_params = tuple(f.name for f in dataclasses.fields(cosmo))
    ln_rate, slopes = _log_rate(cosmo, population, rate_params, z)
    d_ln_z = ln_z[1] - ln_z[0]
    trap = np.full(grid.n_z, d_ln_z)
    trap[[0, -1]] *= 0.5
    return RedshiftSelection(
        fiducial=cosmo,
        ln_z=jnp.asarray(ln_z),
        weights=jnp.asarray(trap * z),
        ln_rate=ln_rate,
        rate_slopes=slopes,
        log_g=jnp.asarray(log_g),
        dlog_g=jnp.asarray(dlog_g),
        nodes=distance_model(z),
        dl_fid=jnp.asarray(dl_fid),
        population=population,
        rate_params=rate_params,
        ln_r0=float(ln_r[0]),
        step=float(ln_r[1] - ln_r[0]),
    )


@jit
def _tabulate(jet, inst, z, dl_fid, a, b, prob, v, w_iota, ln_r, snr_threshold, tau):
    """(g, dg/d ln r), (K, J) each: a, b (K, S, M) per node; the tangent of ln r is one."""

    def at_node(args):
        z_k, d_k, a_k, b_k = args
        # rho (S, M, m) of each state, merger and inclination node.
        rho = jnp.sqrt(jnp.maximum(a_k[..., None] * (1.0 + v**2) ** 2 + b_k[..., None] * v**2, 0.0))

        def g_of(lr):  # (J,) -> (J,)
            r = jnp.exp(lr)
            p_gw = ndtr((r[:, None, None, None] * rho - snr_threshold) / tau)  # (J, S, M, m)
            p_gw = jnp.einsum("s,jsim->jm", prob, p_gw) / rho.shape[1]
            p_grb = detection_probability(jet, inst, z_k, d_k / r[:, None], v[None, :])  # (J, m)
            return jnp.sum(w_iota * p_gw * p_grb, axis=-1)

        return jax.jvp(g_of, (ln_r,), (jnp.ones_like(ln_r),))

    return jax.lax.map(at_node, (z, dl_fid, a, b))


__all__ = [
    "HARD_CUT_TAU",
    "LN_R_RANGE",
    "LOG_FLOOR",
    "Z_MIN",
    "RedshiftSelection",
    "SelectedRedshifts",
    "redshift_selection",
]
