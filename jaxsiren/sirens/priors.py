r"""Short-GRB priors on the inclination and the d_L error of each event (paper Secs. 2.3, 3.2, 5).

The GW likelihood of one event, linearised about the truth with its (d_L, v) Fisher block
Gamma, is $\exp(-\frac12 \Delta^T \Gamma \Delta)$. A prior on v from the GRB breaks the
d_L-v degeneracy near face-on. Two ways to turn this into an error on d_L:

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
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.scipy.special import log_ndtr
from jax.scipy.stats import norm
from jaxtyping import Array, ArrayLike, Float

from jaxsiren._checks import check_range, is_concrete
from jaxsiren._chunks import DEFAULT_CHUNK, as_input, broadcast_flat, event_mesh, map_chunks, to_device
from jaxsiren._compile import jit_when_concrete
from jaxsiren._quadrature import gauss_legendre

# Physical range of v used by the posterior (the paper's positive-v convention).
V_RANGE = (0.0, 1.0)
# Gauss-Legendre nodes in iota over the window where likelihood and prior overlap.
N_POSTERIOR_NODES = 96
# Half-width of the windows, in standard deviations of each factor.
_WINDOW_SIGMAS = 12.0


class Prior(eqx.Module):
    """A prior on v = cos(iota) for one event, given the event's true v (some priors use it)."""

    def log_density_iota(self, iota, v_true):
        """ln p(iota) up to a constant (density in iota, for quadrature in iota)."""
        raise NotImplementedError

    def gaussian_in_v(self, v_true):
        """(mean, precision) if the prior is Gaussian in v, else None."""
        return None

    def support_v(self, v_true):
        """A range (lo, hi) of v outside which the prior is negligible."""
        return V_RANGE

    def sample(self, key):
        """One draw of the true v of a source whose counterpart this prior describes."""
        return self.v_from_deviate(jax.random.normal(key))

    def v_from_deviate(self, xi):
        """The true v of a source from a standard-normal deviate `xi` (the reparameterised
        draw: `sample` is this at ``xi ~ N(0, 1)``); only priors drawn that way have it."""
        raise NotImplementedError(f"{type(self).__name__} is not drawn from a normal deviate")


class _GaussianV(Prior):
    sigma_v: Float[ArrayLike, ""]

    def __check_init__(self):
        check_range("sigma_v", self.sigma_v, 0.0, jnp.inf, lo_open=True, hi_open=True)

    def mean(self, v_true):
        raise NotImplementedError

    def gaussian_in_v(self, v_true):
        return self.mean(v_true), 1.0 / jnp.asarray(self.sigma_v) ** 2

    def log_density_iota(self, iota, v_true):
        v = jnp.cos(iota)
        return -0.5 * ((v - self.mean(v_true)) / self.sigma_v) ** 2 + jnp.log(jnp.sin(iota))

    def support_v(self, v_true):
        m = self.mean(v_true)
        return m - _WINDOW_SIGMAS * self.sigma_v, m + _WINDOW_SIGMAS * self.sigma_v

    @jit_when_concrete
    def v_from_deviate(self, xi):
        # Sources beamed around face-on: v = 1 - |N(0, sigma_v)| (paper Sec. 2.4 with Eq.
        # vprior; face-off folded onto face-on), kept in the physical range v >= 0.
        # |sigma_v xi| (not sigma_v |xi|): the same value, and XLA cannot fuse it into an
        # FMA with the subtraction, so catalogs keep their last bits.
        return jnp.clip(1.0 - jnp.abs(self.sigma_v * xi), 0.0, 1.0)


class FaceOnPrior(_GaussianV):
    r"""$p(v) \propto \exp[-(1 - v)^2/(2\sigma_v^2)]$, centred at face-on (paper Eq. vprior)."""

    def mean(self, v_true):
        return jnp.ones_like(jnp.asarray(v_true, dtype=float))


class MeasuredVPrior(_GaussianV):
    r"""$p(v) \propto \exp[-(v - \bar v)^2/(2\sigma_v^2)]$, $\bar v$ the event's true v.

    The GRB measured v with precision sigma_v (paper Sec. 5.1, "varied v-bar"). Sources
    are drawn as for `FaceOnPrior` (the population is the paper's; only the analysis
    changes).
    """

    def mean(self, v_true):
        return jnp.asarray(v_true, dtype=float)


class JetPrior(Prior):
    r"""Gaussian jet profile $p(\iota) \propto \exp[-\iota^2/(2\sigma_\iota^2)]$ (paper Eq. iota_prior)."""

    sigma_iota: Float[ArrayLike, ""]
    """Width of the jet profile [rad]."""

    def __check_init__(self):
        check_range("sigma_iota [rad]", self.sigma_iota, 0.0, jnp.pi, lo_open=True)

    def log_density_iota(self, iota, v_true):
        return -0.5 * (iota / self.sigma_iota) ** 2

    def support_v(self, v_true):
        return jnp.cos(jnp.minimum(_WINDOW_SIGMAS * self.sigma_iota, jnp.pi)), 1.0

    @jit_when_concrete
    def v_from_deviate(self, xi):
        # iota = |N(0, sigma_iota)| folded onto [0, pi/2] (face-off equivalent to face-on).
        return jnp.abs(jnp.cos(jnp.abs(self.sigma_iota * xi)))


class FlatPrior(Prior):
    """No information from the counterpart: flat in v on the physical range."""

    def log_density_iota(self, iota, v_true):
        return jnp.log(jnp.sin(iota))

    def sample(self, key):
        # Isotropic orientations, face-off folded onto face-on: v uniform in [0, 1].
        return jax.random.uniform(key)


class TabulatedPrior(Prior):
    """A prior on the inclination given as a density in iota on [0, pi/2] (face-off folded).

    Made for priors computed rather than assumed, e.g. the inclinations of the events a
    jet model and an instrument detect (`jaxsiren.joint_rates(...).prior`). `density` is
    p(iota) on the increasing grid `iota` [rad] (any normalisation, >= 0, the sin(iota) of
    isotropy included); between nodes ln p is interpolated linearly. Drawn by inverse CDF
    of a normal deviate, so a catalog or a forecast can use it like the Gaussian priors.
    """

    iota: Float[ArrayLike, " n"]
    """Increasing nodes [rad] in [0, pi/2]."""
    log_density: Float[ArrayLike, " n"]
    """ln p(iota) at the nodes, floored at ln(1e-300) where p = 0."""
    cdf: Float[ArrayLike, " n"]
    """Cumulative distribution at the nodes (trapezoid in p), 0 to 1."""
    iota_max: Float[ArrayLike, ""]
    """Largest iota [rad] where p exceeds 1e-12 of its peak: the support used in quadrature."""

    @classmethod
    def from_density(cls, iota, density) -> "TabulatedPrior":
        """The prior of density p(iota) >= 0 (any normalisation) tabulated at nodes `iota`."""
        iota, p = as_input(iota), as_input(density)
        if iota.ndim != 1 or iota.shape != p.shape or iota.shape[0] < 3:
            raise ValueError("iota and density must be 1-d arrays of the same length (>= 3)")
        check_range("iota [rad]", iota, 0.0, jnp.pi / 2)
        check_range("density", p, 0.0, jnp.inf, hi_open=True)
        return cls(iota, *_tabulate(iota, p))

    def log_density_iota(self, iota, v_true):
        return jnp.interp(iota, self.iota, self.log_density)

    def support_v(self, v_true):
        return jnp.cos(self.iota_max), 1.0

    @jit_when_concrete
    def v_from_deviate(self, xi):
        # Inverse CDF at u = Phi(xi): a smooth function of xi (and of the table).
        u = norm.cdf(xi)
        return jnp.cos(jnp.interp(u, self.cdf, self.iota))


@jax.jit
def _tabulate(iota, p):
    """(ln p normalised to its peak, CDF, iota_max) of `TabulatedPrior.from_density`: one
    compiled program per table size (its array operations, run one by one on a concrete
    table, would compile one program each)."""
    cum = jnp.concatenate([jnp.zeros(1), jnp.cumsum(0.5 * (p[1:] + p[:-1]) * jnp.diff(iota))])
    top = jnp.max(p)
    hi = jnp.max(jnp.where(p > 1e-12 * top, iota, iota[0]))
    return (
        jnp.log(jnp.maximum(p / top, 1e-300)),
        cum / cum[-1],
        jnp.minimum(hi + (iota[1] - iota[0]), iota[-1]),
    )


class DistanceError(eqx.Module):
    """Instrumental d_L error of each event."""

    sigma: Float[Array, "*n"]
    """Standard deviation of d_L [Mpc]; +inf where the Fisher matrix is singular."""
    bias: Float[Array, "*n"]
    """Shift of the posterior mean of d_L from the truth [Mpc]."""
    singular: Array
    """True where (Fisher + prior) cannot be inverted (e.g. v = 1 without a prior)."""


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
    width_l = _WINDOW_SIGMAS / jnp.sqrt(jnp.maximum(kappa, 1e-300))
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
    prior: Prior | None = None,
    method: str = "posterior",
    *,
    v_range: tuple[float, float] = V_RANGE,
    quadrature: bool | None = None,
    n_nodes: int = N_POSTERIOR_NODES,
    distance_prior=None,
    chunk_size: int = DEFAULT_CHUNK,
    devices=None,
) -> DistanceError:
    """Instrumental d_L error of each event from its (d_L, v) Fisher block `fim`.

    `dl` [Mpc] and `v` are the events' true values; `prior` is one of `FaceOnPrior`,
    `MeasuredVPrior`, `JetPrior`, `FlatPrior` (None means flat). `method` is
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
    lo, hi = (float(x) for x in v_range)
    if not -1.0 <= lo < hi <= 1.0:
        raise ValueError(f"v_range must satisfy -1 <= lo < hi <= 1, got {v_range}")
    if is_concrete(fim):
        a = np.asarray(fim)
        if a.shape[-2:] != (2, 2) or not np.all(np.isfinite(a)):
            raise ValueError(f"fim must be finite (..., 2, 2) Fisher blocks over (d_L, v); shape {a.shape}")
        off = np.abs(a[..., 0, 1] - a[..., 1, 0])
        if np.any(off > 1e-8 * np.sqrt(np.abs(a[..., 0, 0] * a[..., 1, 1])) + 1e-300):
            raise ValueError("fim must be symmetric (Fisher blocks over (d_L, v)); F_dv != F_vd")
    if method == "exact":
        # Imported here: the exact posterior builds on this module's priors.
        from jaxsiren.sirens.exact_posterior import exact_error_from_fisher

        return exact_error_from_fisher(
            fim, dl, v, prior, distance_prior, v_range=v_range, chunk_size=chunk_size, devices=devices
        )
    (fim, v), shape = broadcast_flat([fim, v], [2, 0])
    options = (method, quadrature, int(n_nodes))
    mesh = event_mesh(devices)
    out = map_chunks(_distance_error_chunk, (fim, v), (prior, (lo, hi), options), int(chunk_size), mesh)
    return jax.tree.map(lambda x: to_device(x.reshape(shape), mesh), out)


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
