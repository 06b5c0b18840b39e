r"""Short-GRB priors on the inclination (paper Secs. 2.3, 3.2, 5): a prior on v = cos(iota)
from the GRB breaks the d_L-v degeneracy near face-on. Each prior gives its density in
iota, the window where it lives, and (where it has one) its Gaussian form in v; the d_L
error they lead to is `jaxsiren.sirens.distance_errors`.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.scipy.stats import norm
from jaxtyping import Array, ArrayLike, Float

from jaxsiren._checks import check_range
from jaxsiren._chunks import as_input
from jaxsiren._compile import jit_when_concrete

# Physical range of v used by the posterior (the paper's positive-v convention).
V_RANGE = (0.0, 1.0)
# Gauss-Legendre nodes in iota over the window where likelihood and prior overlap.
N_POSTERIOR_NODES = 96
# Half-width of the windows, in standard deviations of each factor.
WINDOW_SIGMAS = 12.0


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
        return m - WINDOW_SIGMAS * self.sigma_v, m + WINDOW_SIGMAS * self.sigma_v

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
        return jnp.cos(jnp.minimum(WINDOW_SIGMAS * self.sigma_iota, jnp.pi)), 1.0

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


class PriorTable(eqx.Module):
    """K `TabulatedPrior`s on one iota grid, one chosen per event by an index: priors that
    differ from event to event, such as the inclination prior conditioned on redshift
    (`jaxsiren.sirens.conditioned_prior`), in one batched, traceable `distance_error`
    (its ``prior_index``)."""

    iota: Float[ArrayLike, " n"]
    log_density: Float[ArrayLike, "k n"]
    cdf: Float[ArrayLike, "k n"]
    iota_max: Float[ArrayLike, " k"]

    @classmethod
    def stack(cls, priors) -> "PriorTable":
        """The table of `TabulatedPrior`s sharing one grid (checked)."""
        priors = tuple(priors)
        if not priors or not all(isinstance(p, TabulatedPrior) for p in priors):
            raise ValueError("priors: a PriorTable stacks one or more TabulatedPrior")
        grid = np.asarray(priors[0].iota)
        if any(not np.array_equal(np.asarray(p.iota), grid) for p in priors):
            raise ValueError("priors: the TabulatedPriors of a PriorTable must share one iota grid")
        fields = ("log_density", "cdf", "iota_max")
        rows = [jnp.stack([jnp.asarray(getattr(p, f)) for p in priors]) for f in fields]
        return cls(jnp.asarray(grid), *rows)

    @property
    def n_priors(self) -> int:
        return int(jnp.shape(self.log_density)[0])

    def select(self, index) -> TabulatedPrior:
        """The prior number `index` (a scalar: under vmap, one event's)."""
        return TabulatedPrior(self.iota, self.log_density[index], self.cdf[index], self.iota_max[index])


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
