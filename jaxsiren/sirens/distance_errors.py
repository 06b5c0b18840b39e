r"""The d_L error of each event from its (d_L, v) Fisher block and a prior on v (paper
Secs. 3.2, 5), three ways.

The GW likelihood of one event, linearised about the truth with its (d_L, v) Fisher block
Gamma, is $\exp(-\frac12 \Delta^T \Gamma \Delta)$. A prior on v from the GRB breaks the
d_L-v degeneracy near face-on. Turning this into an error on d_L:

* ``method="gaussian"``: invert Gamma + diag(0, 1/sigma_v^2) (Gaussian priors in v only);
  the paper's simplified formulas (Eqs. simplified fisher and new_error) are its limits.
* ``method="posterior"`` (default): the paper's "integrating over the entire distribution".
  d_L is Gaussian given v, so it is marginalised analytically; the posterior of v,
  $\propto \exp[-\frac12 \kappa (v - v_0)^2] p(v)$ with $\kappa = \Gamma_{vv} -
  \Gamma_{dv}^2/\Gamma_{dd}$, is truncated to its physical range (v <= 1; the paper keeps
  v >= 0, face-on and face-off being equivalent), and its mean and variance set those of
  d_L: $E[d] = d_0 - (\Gamma_{dv}/\Gamma_{dd})(E[v] - v_0)$,
  $Var[d] = 1/\Gamma_{dd} + (\Gamma_{dv}/\Gamma_{dd})^2 Var[v]$. Gaussian priors use the
  truncated-normal closed form; any prior can use fixed-node quadrature in iota.
* ``method="exact"``: the likelihood is Gaussian in the two polarisation amplitudes, not
  in (d_L, v); the block determines their Fisher matrix, and the exact posterior follows
  (`jaxsiren.sirens.exact_posterior`). `fisher_validity` compares it with the others.
"""

import jax
import jax.numpy as jnp
import numpy as np
from jax.scipy.special import log_ndtr
from jaxtyping import ArrayLike, Float

from jaxsiren._checks import is_concrete
from jaxsiren._chunks import DEFAULT_CHUNK, broadcast_flat, event_mesh, map_chunks, to_device
from jaxsiren._quadrature import gauss_legendre
from jaxsiren.sirens.exact_posterior import exact_error_from_fisher
from jaxsiren.sirens.priors import (
    N_POSTERIOR_NODES,
    V_RANGE,
    WINDOW_SIGMAS,
    DistanceError,
    FlatPrior,
    Prior,
    PriorTable,
)


def _blocks(fim):
    fim = jnp.asarray(fim)
    return fim[..., 0, 0], fim[..., 0, 1], fim[..., 1, 1]


def _truncated_normal_moments(mu, sd, lo, hi):
    """Mean and variance of N(mu, sd^2) truncated to [lo, hi], stable in log space."""
    a, b = (lo - mu) / sd, (hi - mu) / sd
    log_z = log_ndtr(b) + jnp.log1p(-jnp.exp(log_ndtr(a) - log_ndtr(b)))
    log_phi = lambda x: -0.5 * x**2 - 0.5 * jnp.log(2 * jnp.pi)  # noqa: E731
    ra, rb = jnp.exp(log_phi(a) - log_z), jnp.exp(log_phi(b) - log_z)
    mean = mu + sd * (ra - rb)
    var = sd**2 * (1.0 + a * ra - b * rb - (ra - rb) ** 2)
    return mean, var


def _v_moments_closed_form(kappa, v0, prior_mean, prior_prec, lo, hi):
    prec = kappa + prior_prec
    mu = (kappa * v0 + prior_prec * prior_mean) / prec
    return _truncated_normal_moments(mu, 1.0 / jnp.sqrt(prec), lo, hi)


def _v_moments_quadrature(kappa, v0, prior, lo, hi, n_nodes):
    # Window: where the likelihood and the prior overlap, inside [lo, hi]; in iota.
    width_l = WINDOW_SIGMAS / jnp.sqrt(jnp.maximum(kappa, 1e-300))
    p_lo, p_hi = prior.support_v(v0)
    w_lo = jnp.clip(jnp.maximum(v0 - width_l, p_lo), lo, hi)
    w_hi = jnp.clip(jnp.minimum(v0 + width_l, p_hi), lo, hi)
    empty = w_hi <= w_lo  # likelihood and prior in conflict: integrate the whole range
    w_lo, w_hi = jnp.where(empty, lo, w_lo), jnp.where(empty, hi, w_hi)
    iota, w = gauss_legendre(jnp.arccos(w_hi), jnp.arccos(w_lo), n_nodes)
    v = jnp.cos(iota)
    log_p = -0.5 * kappa[..., None] * (v - v0[..., None]) ** 2 + prior.log_density_iota(iota, v0[..., None])
    p = w * jnp.exp(log_p - jnp.max(log_p, axis=-1, keepdims=True))
    norm = jnp.sum(p, axis=-1)
    mean = jnp.sum(p * v, axis=-1) / norm
    var = jnp.sum(p * (v - mean[..., None]) ** 2, axis=-1) / norm
    return mean, var


METHODS = ("posterior", "gaussian", "exact")


def distance_error(
    fim: Float[ArrayLike, "*n 2 2"],
    dl: Float[ArrayLike, "*n"],
    v: Float[ArrayLike, "*n"],
    prior: Prior | PriorTable | None = None,
    method: str = "posterior",
    *,
    v_range: tuple[float, float] = V_RANGE,
    quadrature: bool | None = None,
    n_nodes: int = N_POSTERIOR_NODES,
    distance_prior=None,
    prior_index=None,
    chunk_size: int = DEFAULT_CHUNK,
    devices=None,
) -> DistanceError:
    """Instrumental d_L error of each event from its (d_L, v) Fisher block `fim`.

    `dl` [Mpc] and `v` are the events' true values; `prior` is one of `FaceOnPrior`,
    `MeasuredVPrior`, `JetPrior`, `FlatPrior` (None means flat), or a `PriorTable` with
    `prior_index` (ints, shaped like `v`) choosing each event's prior. `method` is
    "posterior" (default; see the module docstring), "gaussian" or "exact". For
    "posterior", `quadrature` forces the fixed-node quadrature (default: closed form for
    Gaussian priors, quadrature otherwise). "exact": the exact (d_L, v) posterior the
    block implies (`jaxsiren.sirens.exact_posterior`: the likelihood is Gaussian in the
    two polarisation amplitudes, not in (d_L, v)) with the d_L prior `distance_prior` (a
    `DistancePrior`; default flat): its standard deviation and mean shift. It refuses
    |v| = 1, where the block no longer determines the amplitudes' Fisher matrix.

    Never NaN: where Fisher plus prior is singular (v = 1 without a prior, method
    "gaussian"; a zero block, no detector on; a block that is not positive semi-definite),
    sigma is +inf and `singular` is True. A concrete `fim` that is not finite and
    symmetric is refused. The
    batch runs through one compiled program of `chunk_size` events; a new sigma_v reuses
    it. `devices` (default: every device JAX sees) shards the events over devices, as in
    `jaxsiren.snr`.
    """
    prior = FlatPrior() if prior is None else prior
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    table = isinstance(prior, PriorTable)
    if table != (prior_index is not None):
        raise ValueError("prior_index: give it with a PriorTable prior, and only then")
    if table and method == "gaussian":
        raise ValueError("method 'gaussian' needs a prior Gaussian in v; a PriorTable is not")
    if table and is_concrete(prior_index):
        idx = np.asarray(prior_index)
        if not (np.issubdtype(idx.dtype, np.integer) and np.all((idx >= 0) & (idx < prior.n_priors))):
            raise ValueError(f"prior_index: integers in [0, {prior.n_priors - 1}], one per event")
    lo, hi = (float(x) for x in v_range)
    if not -1.0 <= lo < hi <= 1.0:
        raise ValueError(f"v_range must satisfy -1 <= lo < hi <= 1, got {v_range}")
    if is_concrete(fim):
        a = np.asarray(fim)
        if a.shape[-2:] != (2, 2) or not np.all(np.isfinite(a)):
            raise ValueError(f"fim must be finite (..., 2, 2) Fisher blocks over (d_L, v); shape {a.shape}")
        off = np.abs(a[..., 0, 1] - a[..., 1, 0])
        # sqrt|a| sqrt|d|, not sqrt|a d|: no overflow for entries up to float64's largest.
        scale = np.sqrt(np.abs(a[..., 0, 0])) * np.sqrt(np.abs(a[..., 1, 1]))
        if np.any(off > 1e-8 * scale + 1e-300):
            raise ValueError("fim must be symmetric (Fisher blocks over (d_L, v)); F_dv != F_vd")
    if method == "exact":
        return exact_error_from_fisher(
            fim, dl, v, prior, distance_prior, v_range=v_range, chunk_size=chunk_size, devices=devices,
            prior_index=prior_index,
        )  # fmt: skip
    options = (method, quadrature, int(n_nodes))
    mesh = event_mesh(devices)
    if table:
        # The index travels with the events (as a float: exact for any table size).
        (fim, v, index), shape = broadcast_flat([fim, v, prior_index], [2, 0, 0])
        out = map_chunks(_table_chunk, (fim, v, index), (prior, (lo, hi), options), int(chunk_size), mesh)
    else:
        (fim, v), shape = broadcast_flat([fim, v], [2, 0])
        out = map_chunks(_distance_error_chunk, (fim, v), (prior, (lo, hi), options), int(chunk_size), mesh)
    return jax.tree.map(lambda x: to_device(x.reshape(shape), mesh), out)


def _table_chunk(batch, shared) -> DistanceError:
    """`_distance_error_chunk` event by event, each with its row of the `PriorTable`."""
    fim, v0, index = batch
    table, v_range, options = shared

    def one(f, v, i):
        err = _distance_error_chunk((f[None], v[None]), (table.select(i.astype(int)), v_range, options))
        return jax.tree.map(lambda x: x[0], err)

    return jax.vmap(one)(fim, v0, index)


def _distance_error_chunk(batch, shared) -> DistanceError:
    fim, v0 = batch
    prior, (lo, hi), (method, quadrature, n_nodes) = shared
    g_dd, g_dv, g_vv = _blocks(fim)
    # A block that is no Fisher matrix (not positive semi-definite beyond round-off).
    not_psd = (g_dd < 0.0) | (g_vv < 0.0) | (g_dd * g_vv - g_dv**2 < -1e-10 * jnp.abs(g_dd * g_vv))
    gauss = prior.gaussian_in_v(v0)
    if method == "gaussian":
        if gauss is None:
            raise ValueError(f"method 'gaussian' needs a prior Gaussian in v; {type(prior).__name__} is not")
        m, p = gauss
        p_vv = g_vv + p
        det = g_dd * p_vv - g_dv**2
        singular = (det <= 1e-12 * g_dd * p_vv) | not_psd
        safe_det = jnp.where(singular, 1.0, det)
        var = jnp.where(singular, jnp.inf, p_vv / safe_det)
        # Mean shift: Sigma (0, p (m - v0)); its d_L component.
        bias = jnp.where(singular, 0.0, -g_dv / safe_det * p * (m - v0))
        return DistanceError(sigma=jnp.sqrt(var), bias=bias, singular=singular)
    # No information on d_L (a zero block: no detector observed), or a block that is no
    # Fisher matrix (not positive semi-definite beyond round-off): sigma is +inf, computed
    # through a unit block so that neither value nor gradient meets 1/0.
    empty = ~(g_dd > 0.0) | not_psd
    g_dd, g_dv, g_vv = (jnp.where(empty, x, g) for x, g in ((1.0, g_dd), (0.0, g_dv), (1.0, g_vv)))
    kappa = jnp.maximum(g_vv - g_dv**2 / g_dd, 0.0)  # Schur complement; >= 0 up to round-off
    use_quad = gauss is None if quadrature is None else quadrature
    if use_quad:
        mean_v, var_v = _v_moments_quadrature(kappa, v0, prior, lo, hi, n_nodes)
    else:
        mean_v, var_v = _v_moments_closed_form(kappa, v0, gauss[0], gauss[1], lo, hi)
    slope = g_dv / g_dd
    var = 1.0 / g_dd + slope**2 * var_v
    return DistanceError(
        sigma=jnp.where(empty, jnp.inf, jnp.sqrt(var)),
        bias=jnp.where(empty, 0.0, -slope * (mean_v - v0)),
        singular=empty,
    )


FISHER_TOLERANCE = 0.1
"""Our assumption: a Fisher (d_L) error within 10% of the exact one is trusted. The paper's
GRB priors stay within 5-8% of the exact posterior down to rho = 12 (a brute-force grid);
beyond 10% the Gaussian, not the signal, sets the error."""
UNINFORMATIVE = 1.0
"""Our assumption: an event whose exact sigma_dL/d_L reaches 1 does not measure its
distance; it is left out of sigma(H0), and counted."""


def fisher_validity(
    fim, dl, v, prior: Prior | None = None, distance_prior=None, method="posterior", **options
):
    """(sigma_Fisher / sigma_exact, sigma_exact) of each event: how far the error of
    `distance_error(fim, dl, v, prior, method)` is from the exact posterior's of the same
    block (1: the Gaussian holds; beyond `FISHER_TOLERANCE` it fails). Where both are
    infinite (no information) the ratio is 1; where only the Fisher one is, inf; where
    only the exact one is, 0."""
    gauss = distance_error(fim, dl, v, prior, method, distance_prior=distance_prior).sigma
    exact = exact_error_from_fisher(fim, dl, v, prior, distance_prior, **options).sigma
    both_inf = jnp.isinf(gauss) & jnp.isinf(exact)
    ratio = jnp.where(jnp.isinf(exact), 0.0, gauss / jnp.where(jnp.isinf(exact), 1.0, exact))
    return jnp.where(both_inf, 1.0, ratio), exact


__all__ = ["FISHER_TOLERANCE", "METHODS", "UNINFORMATIVE", "distance_error", "fisher_validity"]
