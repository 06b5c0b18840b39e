r"""The exact (d_L, v) posterior of one event, where the Fisher matrix's Gaussian fails.

With every other parameter fixed, the strain depends on d_L and v = cos(iota) only through
two amplitudes: $h = u[(1+v^2) h_+ + 2v\, h_\times]$, $u = d_0/d_L$, where $h_+$ and
$h_\times$ are the plus and cross parts at the true distance $d_0$ and v = 0, 1 (the
strain envelope is a real amplitude times $(1+v^2)F_+ + 2ivF_\times$). Their noise-weighted
inner products are ${\rm Re}\langle h_+|h_\times\rangle = 0$, $\langle h_+|h_+\rangle = P$
and $\langle h_\times|h_\times\rangle = X$: what `polarisation_snr2` returns. So with
$a = (1+v^2)u$, $b = 2vu$ the likelihood is exactly

$\ln L = -\tfrac12 [P (a - \hat a)^2 + X (b - \hat b)^2]$,

with $(\hat a, \hat b) = (1 + v_0^2, 2 v_0)$ for noise-free data and, in a noise
realisation, those plus independent N(0, 1/P) and N(0, 1/X) deviates (the noise's
projections on the two orthogonal directions). For fixed v it is Gaussian in u with
precision $K(v) = P(1+v^2)^2 + 4Xv^2$, so the posterior is integrated on a grid adapted to
each v: Gauss-Legendre in iota over the window where the likelihood (its Fisher width in
v, 12 of them either side) and the v prior overlap, and Gauss-Legendre in u over 10 of
the Gaussian's widths either side of its peak, cut at $u = d_0/d_{max}$. The d_L prior
(`DistancePrior`: flat, Euclidean ~ d^2, or uniform in comoving volume and source-frame
time of a cosmology) multiplies it, with the Jacobian $d_0/u^2$ of d_L = d_0/u.

Two answers: `exact_distance_error` is the zero-noise posterior (its standard deviation
and the shift of its mean); ``noise=True`` averages over noise realisations by 2-D
Gauss-Hermite quadrature: the expected posterior width, and the bias and RMS of the
posterior mean about the truth.

`exact_distance_error` holds the nuisance parameters at their true values (the paper's
assumption). ``distance_error(fim, dl, v, prior, method="exact")`` starts from a (d_L, v)
Fisher block instead (`exact_error_from_fisher`): the block is carried exactly to the
amplitudes' Fisher matrix G (`amplitude_gram`; the likelihood above with
$P (a-\hat a)^2 + 2C (a-\hat a)(b-\hat b) + X (b-\hat b)^2$), so a `marginal_fisher`
block brings its nuisance parameters in as their Gaussian Schur complement around the
amplitudes.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.scipy.special import logsumexp
from jaxtyping import Array, ArrayLike, Float

from jaxsiren._checks import check_range
from jaxsiren._chunks import DEFAULT_CHUNK, broadcast_flat, event_mesh, map_chunks, to_device
from jaxsiren._compile import jit_when_concrete
from jaxsiren._quadrature import gauss_legendre
from jaxsiren.cosmology import Cosmology, luminosity_distance
from jaxsiren.sirens.priors import V_RANGE, WINDOW_SIGMAS, DistanceError, FlatPrior, Prior, PriorTable

N_IOTA, N_U, N_NOISE = 96, 64, 5
"""Gauss-Legendre nodes in iota and in u per event, Gauss-Hermite nodes per noise axis."""
U_WINDOW = 10.0
"""Half-width of the window in u, in widths of the Gaussian in u (the window in v is the
priors' `WINDOW_SIGMAS` Fisher widths)."""
_LOG_ZERO = -1e30
"""ln of a density that is zero (outside a prior's support): finite, so no NaN."""


class DistancePrior(eqx.Module):
    """A prior on d_L tabulated as ln p against ln d_L [Mpc] (linear in between; zero
    outside the table). Flat and Euclidean priors are exact in this form."""

    log_dl: Float[Array, " n"]
    log_density: Float[Array, " n"]

    @classmethod
    def flat(cls, dl_max: float = 3e5) -> "DistancePrior":
        """p(d_L) uniform on (0, dl_max] [Mpc]."""
        check_range("dl_max [Mpc]", dl_max, 0.0, np.inf, lo_open=True, hi_open=True)
        log_d = jnp.linspace(np.log(1e-3), np.log(dl_max), 2)
        return cls(log_d, jnp.zeros(2))

    @classmethod
    def euclidean(cls, dl_max: float = 3e5) -> "DistancePrior":
        """p(d_L) ~ d_L^2 on (0, dl_max] [Mpc]: uniform in Euclidean volume."""
        check_range("dl_max [Mpc]", dl_max, 0.0, np.inf, lo_open=True, hi_open=True)
        log_d = jnp.linspace(np.log(1e-3), np.log(dl_max), 2)
        return cls(log_d, 2.0 * log_d)

    @classmethod
    def comoving(cls, cosmo: Cosmology, z_max: float = 20.0, n: int = 2048) -> "DistancePrior":
        """Uniform in comoving volume and source-frame time: p(z) ~ dV_C/dz / (1+z), as a
        density in d_L (divided by d d_L/dz), up to `z_max`."""
        check_range("z_max", z_max, 0.0, 1e3, lo_open=True)
        return cls(*_comoving_table(cosmo, jnp.geomspace(1e-5, z_max, n)))

    def log_prob(self, dl):
        """ln p(d_L) up to a constant; `_LOG_ZERO` outside the table."""
        log_d = jnp.log(jnp.maximum(dl, 1e-300))
        inside = (log_d >= self.log_dl[0]) & (log_d <= self.log_dl[-1])
        return jnp.where(inside, jnp.interp(log_d, self.log_dl, self.log_density), _LOG_ZERO)

    @property
    def dl_max(self):
        return jnp.exp(self.log_dl[-1])


@jit_when_concrete
def _comoving_table(cosmo: Cosmology, z):
    """(ln d_L, ln p(d_L)) of `DistancePrior.comoving` on the redshifts `z`: one program."""
    dl = luminosity_distance(cosmo, z)
    ddl = jax.vmap(jax.grad(lambda x: luminosity_distance(cosmo, x)))(z)
    d_c = dl / (1.0 + z)
    # dV_C/dz ~ d_C^2 d d_C/dz and d d_C/dz = (d d_L/dz - d_C)/(1+z).
    log_p = 2.0 * jnp.log(d_c) + jnp.log((ddl - d_c) / (1.0 + z)) - jnp.log1p(z) - jnp.log(ddl)
    return jnp.log(dl), log_p


class NoiseAveragedError(eqx.Module):
    """The exact posterior averaged over noise realisations [Mpc]."""

    sigma: Float[Array, "*n"]
    """Expected posterior standard deviation of d_L."""
    rms: Float[Array, "*n"]
    """RMS of the posterior mean about the true d_L."""
    bias: Float[Array, "*n"]
    """Mean of (posterior mean - true d_L)."""


def _moments(gram, dl0, v0, y_hat, prior: Prior, dprior: DistancePrior, lo, hi, n_iota, n_u):
    """(mean, sd) of d_L [Mpc] of one event's posterior for measured amplitudes y_hat =
    (a_hat, b_hat); `gram` = (P, C, X), the amplitudes' Fisher matrix [[P, C], [C, X]]."""
    plus, mixed, cross = gram

    def quad(c1, c2, d1, d2):  # c^T G d
        return plus * c1 * d1 + mixed * (c1 * d2 + c2 * d1) + cross * c2 * d2

    # The Fisher width in v (the Schur complement in (u, v) at u = 1; invariant under
    # d -> u): the amplitudes' derivatives are (1 + v^2, 2v) in u and (2v, 2) in v.
    ju, jv = (1.0 + v0**2, 2.0 * v0), (2.0 * v0, 2.0)
    f_uu, f_uv, f_vv = quad(*ju, *ju), quad(*ju, *jv), quad(*jv, *jv)
    kappa = jnp.maximum(f_vv - f_uv**2 / jnp.maximum(f_uu, 1e-300), 1e-300)
    width = WINDOW_SIGMAS / jnp.sqrt(kappa)
    p_lo, p_hi = prior.support_v(v0)
    w_lo = jnp.clip(jnp.maximum(v0 - width, p_lo), lo, hi)
    w_hi = jnp.clip(jnp.minimum(v0 + width, p_hi), lo, hi)
    empty = w_hi <= w_lo
    # The windows are held fixed under differentiation (they only place the nodes; the
    # integrand beyond them is negligible), as the Fisher grids' cut-offs are: arccos's
    # derivative at a window edge of v = 1 is infinite.
    w_lo, w_hi = (jax.lax.stop_gradient(x) for x in (jnp.where(empty, lo, w_lo), jnp.where(empty, hi, w_hi)))
    iota, w_iota = gauss_legendre(jnp.arccos(w_hi), jnp.arccos(w_lo), n_iota)
    v = jnp.cos(iota)
    log_prior_v = jnp.log(w_iota) + prior.log_density_iota(iota, v0)
    # For each v the amplitudes are u c, c = (1 + v^2, 2v): the likelihood is Gaussian in u
    # with precision k = c^T G c and peak m = c^T G y_hat / k.
    c = (1.0 + v**2, 2.0 * v)
    k = quad(*c, *c)
    m = quad(*c, *y_hat) / k
    u_min = dl0 / dprior.dl_max
    u_lo = jnp.maximum(m - U_WINDOW / jnp.sqrt(k), u_min)
    u_hi = jnp.maximum(m + U_WINDOW / jnp.sqrt(k), 2.0 * u_min)
    u, w_u = gauss_legendre(jax.lax.stop_gradient(u_lo), jax.lax.stop_gradient(u_hi), n_u)  # (n_iota, n_u)
    d = dl0 / u
    ra, rb = c[0][:, None] * u - y_hat[0], c[1][:, None] * u - y_hat[1]
    log_l = -0.5 * quad(ra, rb, ra, rb)
    log_w = log_prior_v[:, None] + jnp.log(w_u) + log_l + dprior.log_prob(d) + jnp.log(dl0 / u**2)
    p = jnp.exp(log_w - logsumexp(log_w))
    mean = jnp.sum(p * d)
    sd = jnp.sqrt(jnp.sum(p * (d - mean) ** 2))
    return mean, sd


def _exact_chunk(batch, shared):
    plus, mixed, cross, dl0, v0, index = batch
    table, dprior, (lo, hi), (n_iota, n_u, n_noise) = shared
    det = plus * cross - mixed**2
    # No signal (a zero Gram matrix), or a matrix that is no Fisher matrix (not positive
    # definite beyond round-off): flagged, and computed through a unit matrix so that no
    # value or gradient meets 1/0.
    good = (plus > 0.0) & (cross > 0.0) & (det > 1e-12 * plus * cross)
    plus, cross = jnp.where(good, plus, 1.0), jnp.where(good, cross, 1.0)
    mixed, det = jnp.where(good, mixed, 0.0), jnp.where(good, det, 1.0)

    def one(p, c, x, dt, d, v, i):
        prior = table.select(i.astype(int)) if isinstance(table, PriorTable) else table
        y0 = (1.0 + v**2, 2.0 * v)
        gram = (p, c, x)
        if n_noise == 0:
            return _moments(gram, d, v, y0, prior, dprior, lo, hi, n_iota, n_u)
        t, w = np.polynomial.hermite_e.hermegauss(n_noise)
        w = w / w.sum()
        ta, tb = np.meshgrid(t, t, indexing="ij")
        ww = jnp.asarray(np.outer(w, w).ravel())
        # Noise deviates of covariance G^-1 = L L^T: L = [[sqrt(X/det), 0], [-C/sqrt(X det), 1/sqrt(X)]].
        l11, l21, l22 = jnp.sqrt(x / dt), -c / jnp.sqrt(x * dt), 1.0 / jnp.sqrt(x)

        def realisation(na, nb):
            y_hat = (y0[0] + l11 * na, y0[1] + l21 * na + l22 * nb)
            return _moments(gram, d, v, y_hat, prior, dprior, lo, hi, n_iota, n_u)

        mean, sd = jax.vmap(realisation)(jnp.asarray(ta.ravel()), jnp.asarray(tb.ravel()))
        err = mean - d
        return jnp.sum(ww * sd), jnp.sqrt(jnp.sum(ww * err**2)), jnp.sum(ww * err)

    out = jax.vmap(one)(plus, mixed, cross, det, dl0, v0, index)
    return tuple(jnp.where(good, x, jnp.inf if i < 2 else 0.0) for i, x in enumerate(out)) + (~good,)


@jit_when_concrete
def amplitude_gram(fim, dl, v):
    """(P, C, X): the amplitudes' Fisher matrix [[P, C], [C, X]] of a (d_L, v) Fisher
    block `fim` at the true `dl` [Mpc] and `v`: $F = J^T G J$ with J the Jacobian of
    $(a, b) = ((1+v^2) d_0/d_L, 2v d_0/d_L)$, inverted exactly. For the paper's block
    (every other parameter known) C = 0 and (P, X) are `polarisation_snr2`'s; for a
    `marginal_fisher` block, G is the Gaussian Schur complement of the nuisance
    parameters carried to the amplitudes. det J = -2(1 - v^2)/d_L: the inversion loses
    ~(1 - v^2)^-2 in relative precision, 1e-8 at v = 0.9999.
    """
    fim = jnp.asarray(fim)
    dl, v = jnp.asarray(dl), jnp.asarray(v)
    det_j = -2.0 * (1.0 - v**2) / dl
    # J^-1 = [[2, -2v], [2v/dl, -(1 + v^2)/dl]] / det J; G = J^-T F J^-1.
    safe = jnp.where(jnp.abs(det_j) > 0.0, det_j, 1.0)
    inv = (
        jnp.stack(
            [
                jnp.stack([2.0 * jnp.ones_like(v), -2.0 * v], -1),
                jnp.stack([2.0 * v / dl, -(1.0 + v**2) / dl], -1),
            ],
            -2,
        )
        / safe[..., None, None]
    )
    gram = jnp.swapaxes(inv, -1, -2) @ fim @ inv
    return gram[..., 0, 0], 0.5 * (gram[..., 0, 1] + gram[..., 1, 0]), gram[..., 1, 1]


def exact_error_from_fisher(
    fim: Float[ArrayLike, "*n 2 2"],
    dl: Float[ArrayLike, "*n"],
    v: Float[ArrayLike, "*n"],
    prior: Prior | None = None,
    distance_prior: DistancePrior | None = None,
    **options,
) -> DistanceError | NoiseAveragedError:
    """`exact_distance_error` of events given their (d_L, v) Fisher block instead of the
    polarisation SNRs (`amplitude_gram`): what ``distance_error(..., method="exact")``
    runs. `fim` may be a `marginal_fisher` block; `prior` a `PriorTable` with the option
    ``prior_index``. |v| = 1 (no inverse Jacobian) is refused."""
    check_range(
        "|v| (method 'exact': its Jacobian is singular at 1)", jnp.abs(jnp.asarray(v)), 0.0, 1.0, hi_open=True
    )
    gram = amplitude_gram(fim, dl, v)
    return _exact(gram, dl, v, prior, distance_prior, **options)


def exact_distance_error(
    plus: Float[ArrayLike, "*n"],
    cross: Float[ArrayLike, "*n"],
    dl: Float[ArrayLike, "*n"],
    v: Float[ArrayLike, "*n"],
    prior: Prior | None = None,
    distance_prior: DistancePrior | None = None,
    *,
    noise: bool = False,
    v_range: tuple[float, float] = V_RANGE,
    n_iota: int = N_IOTA,
    n_u: int = N_U,
    n_noise: int = N_NOISE,
    chunk_size: int = DEFAULT_CHUNK,
    devices=None,
) -> DistanceError | NoiseAveragedError:
    """The exact d_L error of each event from its plus and cross SNR^2 (module docstring).

    `plus`, `cross`: `polarisation_snr2` of the events at their true d_L `dl` [Mpc]; `v`
    their true cos(iota); `prior` the v prior (default flat), `distance_prior` the d_L
    prior (default `DistancePrior.flat()`). Without `noise`: a `DistanceError` of the
    zero-noise posterior (sigma = its standard deviation, bias = its mean - dl); with
    `noise`: a `NoiseAveragedError` over `n_noise`^2 Gauss-Hermite noise realisations.
    A source with no signal (plus or cross 0) gets sigma = inf, flagged singular. Batched,
    chunked and sharded like `distance_error`; differentiable in every input.
    """
    for name, x in (("plus", plus), ("cross", cross)):
        check_range(f"{name} (SNR^2)", x, 0.0, np.inf, hi_open=True)
    plus = jnp.asarray(plus)
    return _exact((plus, jnp.zeros_like(plus), cross), dl, v, prior, distance_prior, noise=noise,
                  v_range=v_range, n_iota=n_iota, n_u=n_u, n_noise=n_noise, chunk_size=chunk_size,
                  devices=devices)  # fmt: skip


def _exact(
    gram, dl, v, prior, distance_prior, *, noise=False, v_range=V_RANGE, n_iota=N_IOTA, n_u=N_U,
    n_noise=N_NOISE, chunk_size=DEFAULT_CHUNK, devices=None, prior_index=None,
):  # fmt: skip
    prior = FlatPrior() if prior is None else prior
    dprior = DistancePrior.flat() if distance_prior is None else distance_prior
    lo, hi = (float(x) for x in v_range)
    if not -1.0 <= lo < hi <= 1.0:
        raise ValueError(f"v_range must satisfy -1 <= lo < hi <= 1, got {v_range}")
    check_range("dl [Mpc]", dl, 0.0, np.inf, lo_open=True, hi_open=True)
    check_range("v", v, lo, hi)
    if min(n_iota, n_u) < 8 or (noise and n_noise < 2):
        raise ValueError(f"n_iota and n_u must be >= 8 and n_noise >= 2, got {n_iota}, {n_u}, {n_noise}")
    # A `PriorTable`: each event's row by `prior_index` (it travels with the events).
    index = jnp.zeros(()) if prior_index is None else prior_index
    flat, shape = broadcast_flat([*gram, dl, v, index], [0, 0, 0, 0, 0, 0])
    shared = (prior, dprior, (lo, hi), (int(n_iota), int(n_u), int(n_noise) if noise else 0))
    mesh = event_mesh(devices)
    out = map_chunks(_exact_chunk, tuple(flat), shared, int(chunk_size), mesh)
    out = [to_device(x.reshape(shape), mesh) for x in out]
    if noise:
        return NoiseAveragedError(sigma=out[0], rms=out[1], bias=out[2])
    mean, sd, singular = out[0], out[1], out[2]
    return DistanceError(sigma=sd, bias=jnp.where(singular, 0.0, mean - jnp.asarray(dl)), singular=singular)


__all__ = [
    "DistancePrior",
    "NoiseAveragedError",
    "amplitude_gram",
    "exact_distance_error",
    "exact_error_from_fisher",
]
