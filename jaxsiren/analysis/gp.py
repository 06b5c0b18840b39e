r"""Model-independent H(z) from Gaussian-process reconstructions (paper Sec. 3.4, as GaPP).

A zero-mean GP (mean function optional) with a squared-exponential kernel (others
selectable) is trained on $(z_n, d_{obs,n})$ with heteroscedastic noise $\sigma_n$ by
maximising the log marginal likelihood over $(\ln\sigma_f, \ln\ell)$ with optimistix, from
several starts. $d_L$ and $d_L'$ are predicted jointly: the kernel's derivatives come from
JAX autodiff (`DerivativeKernel`), so cov(d_L, d_L') at each z is part of the prediction.
Then $H = c(1+z)^2/[(1+z) d_L' - d_L]$ (flat FRW) with its error propagated through the
joint covariance (``jax.jacfwd``) or by sampling the joint posterior. Observational H(z)
data are reconstructed with the same GP directly (no derivative).

Many sirens (`fit_gp(..., method="binned")`, the default above `DENSE_MAX` events): a
dense GP costs O(N^3) per likelihood (an hour per start at 10^4 events on a 2-core CPU).
The sirens are compressed, bin by bin in z, into the sufficient statistics of a local
linear model f(z) ~ f(c) + f'(c)(z - c) about the bin's weighted mean redshift c: the
weighted mean of the data observes f(c) with variance 1/sum(w), and the weighted slope
observes f'(c) with variance 1/sum(w (z - c)^2), independently (sum w (z - c) = 0). Under
the linear model this is exact: the GP posterior and the hyperparameters' likelihood
surface (up to a constant) are those of the N sirens. What it neglects is f''(c)(z-c)^2/2
inside a bin; after training, that bias is computed from the trained GP's own f'' at every
bin, in units of the bin's error; bins above `BINNED_BIAS_TOL` (1e-3 sigma) are halved and
the GP retrained, and the largest bias left is reported (`GPFit.compression_bias`). The
GP then conditions on a value and a slope observation per bin (`DerivativeKernel`), and
the joint (d_L, d_L') covariance is predicted as before.

Seikel, Clarkson & Smith 2012 (JCAP 06, 036), GaPP; units: z, Mpc, km/s/Mpc.
"""

from importlib import resources

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import tinygp

from jaxsiren._checks import require_x64
from jaxsiren._compile import jit
from jaxsiren.constants import C_KM_S

KERNELS = {
    "squared_exponential": tinygp.kernels.ExpSquared,
    "matern52": tinygp.kernels.Matern52,
    "matern32": tinygp.kernels.Matern32,
    "rational_quadratic": lambda scale: tinygp.kernels.RationalQuadratic(scale=scale, alpha=1.0),
}


class DerivativeKernel(tinygp.kernels.Kernel):
    """Joint kernel of f and f' (Rasmussen & Williams 2006, sec. 9.4) from a base kernel.

    Inputs are pairs (z, is_derivative); `evaluate` sees one pair of points and returns
    k, dk/dz2, dk/dz1 or d2k/dz1dz2, all by jax.grad of the base kernel.
    """

    kernel: tinygp.kernels.Kernel

    def evaluate(self, X1, X2):
        x1, d1 = X1
        x2, d2 = X2
        k = self.kernel.evaluate
        dk1 = jax.grad(k, argnums=0)
        dk2 = jax.grad(k, argnums=1)
        d2k = jax.grad(dk1, argnums=1)
        return jnp.where(d1, jnp.where(d2, d2k(x1, x2), dk1(x1, x2)), jnp.where(d2, dk2(x1, x2), k(x1, x2)))


class GPFit(eqx.Module):
    """A trained GP: data (in scaled units), hyperparameters and the training report."""

    z: jax.Array
    y: jax.Array
    """Data divided by `scale`."""
    sigma: jax.Array
    scale: float
    """Unit of the data (their largest absolute value): keeps sigma_f O(1)."""
    log_amp: jax.Array
    log_scale: jax.Array
    starts: np.ndarray
    """(n_starts, 3): initial (ln sigma_f, ln l) and the reached -ln L of every start."""
    kernel: str = eqx.field(static=True)
    mean: object = eqx.field(static=True, default=None)
    """Mean function of z in data units (or None: zero mean, as GaPP)."""
    is_derivative: jax.Array | None = None
    """Per observation: True where it observes f' (the binned method's slopes); None: all f."""
    compression_bias: float = 0.0
    """Binned method: the largest neglected curvature bias of a bin's value or slope, in
    units of that observation's own error (0 for the dense GP)."""
    n_data: int = eqx.field(static=True, default=0)
    """Sirens the fit was trained on (before any compression)."""

    @property
    def amplitude(self) -> float:
        """sigma_f in data units."""
        return float(np.exp(float(self.log_amp))) * self.scale

    @property
    def length_scale(self) -> float:
        return float(np.exp(float(self.log_scale)))


def _prior_kernel(log_amp, log_scale, z, kernel, derivative, flags=None):
    """(kernel, inputs) of the GP's prior over observations at `z`; `flags` marks those of
    f' (None: all of f)."""
    base = jnp.exp(2.0 * log_amp) * KERNELS[kernel](scale=jnp.exp(log_scale))
    if derivative or flags is not None:
        flags = jnp.zeros(z.shape, bool) if flags is None else flags
        return DerivativeKernel(base), (z, flags)
    return base, z


def _build(log_amp, log_scale, z, sigma, kernel, derivative, flags=None):
    """The GP over observations at `z`; `flags` marks those of f' (None: all of f)."""
    prior, inputs = _prior_kernel(log_amp, log_scale, z, kernel, derivative, flags)
    return tinygp.GaussianProcess(prior, inputs, diag=sigma**2)


@jax.custom_jvp
def _gaussian_nll(cov, y):
    """-ln N(y; 0, cov): 0.5 y^T cov^-1 y + 0.5 ln det cov + 0.5 n ln(2 pi), by Cholesky.

    Its derivative is the textbook one (Rasmussen & Williams 2006, eq. 5.9), d(-ln L) =
    0.5 tr[(cov^-1 - a a^T) d cov] - a^T dy with a = cov^-1 y: one explicit inverse per
    linearisation, its tangent a contraction. At 1,000 sirens on a 2-core CPU the value
    and gradient take 92 ms this way and 159 ms by autodiff through the Cholesky factor
    (the value alone: 15 ms), and a training start 1.07 instead of 1.75 s. The same
    value and, to rounding, the same gradient (tested).
    """
    return _nll_of_factor(jnp.linalg.cholesky(cov), y)


def _nll_of_factor(chol, y):
    white = jax.scipy.linalg.solve_triangular(chol, y, lower=True)
    return 0.5 * white @ white + jnp.sum(jnp.log(jnp.diag(chol))) + 0.5 * y.shape[-1] * jnp.log(2.0 * jnp.pi)


@_gaussian_nll.defjvp
def _gaussian_nll_jvp(primals, tangents):
    cov, y = primals
    d_cov, d_y = tangents
    chol = jnp.linalg.cholesky(cov)
    a = jax.scipy.linalg.cho_solve((chol, True), y)
    inverse = jax.scipy.linalg.cho_solve((chol, True), jnp.eye(y.shape[-1], dtype=cov.dtype))
    # The tangent is linear in (d_cov, d_y) with the inverse fixed: cheap to transpose.
    d_value = 0.5 * jnp.sum(inverse * d_cov) - 0.5 * a @ d_cov @ a + a @ d_y
    return _nll_of_factor(chol, y), d_value


def _training_nll(log_amp, log_scale, z, y, sigma, kernel, flags=None):
    """-ln L of the hyperparameters on observations y at z with errors sigma (`_gaussian_nll`)."""
    prior, inputs = _prior_kernel(log_amp, log_scale, z, kernel, False, flags)
    return _gaussian_nll(prior(inputs, inputs) + jnp.diag(sigma**2), y)


TRAIN_TOL = 1e-6
"""BFGS tolerance (relative and absolute) of the hyperparameter training. On catalogs A-D
(1,000 sirens, 4 starts) 1e-6 moves ln sigma_f and ln l by <= 1e-5 and the 10% depth by
<= 1.3e-6 in z against 1e-9, in 16 steps instead of 39 (the GP of A-D: 39 -> 33 s)."""


@jit
def _train(z, y, sigma, init, kernel, flags=None):
    import optimistix as optx  # here, not at import: 0.12 s of `import jaxsiren`

    def nll(p, _):
        return _training_nll(p[0], p[1], z, y, sigma, kernel, flags)

    solver = optx.BFGS(rtol=TRAIN_TOL, atol=TRAIN_TOL)
    sol = optx.minimise(nll, solver, init, max_steps=400, throw=False)
    return sol.value, nll(sol.value, None)


DENSE_MAX = 2000
"""`fit_gp`'s "auto" method is dense up to this many sirens, binned above."""
DEFAULT_BINS = 64
BINNED_BIAS_TOL = 1e-3
"""Largest curvature bias left in a bin, in units of its own error. The biases of
neighbouring bins share a sign (f'' changes slowly), so they add up rather than average
out: on catalog A (1,000 sirens) a tolerance of 0.1 left sigma_H/H 16% off the dense GP
where sigma_H/H < 0.3, 0.01 left 2.3%, 1e-3 left 0.06% (113 bins)."""
METHODS = ("auto", "dense", "binned")


class BinnedSirens(eqx.Module):
    """Sirens compressed bin by bin (see the module docstring); numpy arrays per bin."""

    centre: np.ndarray
    """Weighted mean redshift c of each bin."""
    value: np.ndarray
    """Weighted mean of the data: observes f(c)."""
    value_sigma: np.ndarray
    slope: np.ndarray
    """Weighted least-squares slope: observes f'(c) (NaN where a bin has no spread in z)."""
    slope_sigma: np.ndarray
    spread: np.ndarray
    """sum w (z - c)^2 / sum w: the value's curvature bias is f''(c) spread / 2."""
    skew: np.ndarray
    """sum w (z - c)^3 / sum w (z - c)^2: the slope's curvature bias is f''(c) skew / 2."""
    count: np.ndarray
    starts: np.ndarray
    """Position of each bin's first siren among the z-sorted sirens."""


def bin_sirens(z, y, sigma, n_bins: int, starts=None) -> BinnedSirens:
    """Compress sirens (z, y, sigma) into `n_bins` bins of equal count in z, or into the
    bins that begin at the positions `starts` of the z-sorted sirens (then `n_bins` is
    ignored)."""
    z, y, sigma = (np.asarray(a, dtype=float) for a in (z, y, sigma))
    order = np.argsort(z, kind="stable")
    z, y, w = z[order], y[order], 1.0 / sigma[order] ** 2
    if starts is None:
        if n_bins < 2:
            raise ValueError(f"n_bins must be >= 2, got {n_bins}")
        starts = np.unique((np.arange(n_bins) * z.size) // n_bins)
    n_bins = len(starts)
    labels = np.searchsorted(starts, np.arange(z.size), side="right") - 1
    w_sum = np.bincount(labels, w, n_bins)
    c = np.bincount(labels, w * z, n_bins) / w_sum
    dz = z - c[labels]
    value = np.bincount(labels, w * y, n_bins) / w_sum
    s2 = np.bincount(labels, w * dz**2, n_bins)
    s3 = np.bincount(labels, w * dz**3, n_bins)
    spread_ok = s2 > 1e-12 * w_sum * np.maximum(c, 1e-3) ** 2
    safe = np.where(spread_ok, s2, 1.0)
    slope = np.where(spread_ok, np.bincount(labels, w * dz * y, n_bins) / safe, np.nan)
    return BinnedSirens(
        centre=c, value=value, value_sigma=1.0 / np.sqrt(w_sum),
        slope=slope, slope_sigma=np.where(spread_ok, 1.0 / np.sqrt(safe), np.inf),
        spread=s2 / w_sum, skew=np.where(spread_ok, s3 / safe, 0.0), count=np.bincount(labels, None, n_bins),
        starts=np.asarray(starts),
    )  # fmt: skip


PAD_TO = 64
PAD_SIGMA = 1e8
"""Observations are padded to a multiple of PAD_TO (one compiled training per size class)
with copies of the first value observation whose error is PAD_SIGMA times the data's
scale: each moves the posterior by ~1e-16 of its own weight, i.e. not at all."""


def _observations(b: BinnedSirens):
    """(z, y, sigma, is_derivative) of the binned values and the slopes that exist, padded
    to a multiple of PAD_TO."""
    has = np.isfinite(b.slope)
    z = np.concatenate([b.centre, b.centre[has]])
    y = np.concatenate([b.value, b.slope[has]])
    s = np.concatenate([b.value_sigma, b.slope_sigma[has]])
    flags = np.concatenate([np.zeros(b.centre.size, bool), np.ones(int(has.sum()), bool)])
    pad = -z.size % PAD_TO
    return (
        np.concatenate([z, np.full(pad, z[0])]),
        np.concatenate([y, np.full(pad, y[0])]),
        np.concatenate([s, np.full(pad, PAD_SIGMA)]),
        np.concatenate([flags, np.zeros(pad, bool)]),
    )


CURVATURE_NODES = 257
"""f'' of a trained GP is evaluated on this many points across the data and interpolated
at the bins' centres: it varies on the kernel's length scale, far wider than a bin, and a
fixed grid keeps the program's shapes (one compile) while bins are split."""


@jit
def _curvature(log_amp, log_scale, z, y, sigma, flags, kernel, at):
    """f''(at) of the trained GP's posterior mean (in the data's scaled units)."""
    flags = jnp.zeros(z.shape, bool) if flags is None else flags
    gp = _build(log_amp, log_scale, z, sigma, kernel, False, flags)
    kern = gp.kernel
    alpha = jnp.linalg.solve(gp.covariance, y - gp.loc)  # (K + diag)^-1 (y - m)

    def mean(x):
        return jax.vmap(lambda zj, fj: kern.evaluate((x, False), (zj, fj)))(z, flags) @ alpha

    return jax.vmap(jax.grad(jax.grad(mean)))(at)


def _curvature_table(fit, z) -> tuple[np.ndarray, np.ndarray]:
    """(grid, |f''| on it) over the sirens' redshift range, for `_bin_bias`."""
    grid = np.linspace(float(np.min(z)), float(np.max(z)), CURVATURE_NODES)
    f2 = _curvature(fit.log_amp, fit.log_scale, fit.z, fit.y, fit.sigma, fit.is_derivative, fit.kernel,
                    grid)  # fmt: skip
    return grid, np.abs(np.asarray(f2))


def _bin_bias(curvature, b: BinnedSirens) -> np.ndarray:
    """Per bin: max(|f''| spread/2 / value_sigma, |f''| |skew|/2 / slope_sigma), with f''
    of the trained GP's posterior mean at the bin's centre (the curvature the compression
    drops); `curvature` is `_curvature_table`'s (grid, |f''|)."""
    f2 = np.interp(b.centre, *curvature)
    on_value = f2 * b.spread / 2 / b.value_sigma
    on_slope = np.where(np.isfinite(b.slope), f2 * np.abs(b.skew) / 2 / b.slope_sigma, 0.0)
    return np.maximum(on_value, on_slope)


def _split(z, ys, ss, b: BinnedSirens, curvature, tol: float) -> BinnedSirens:
    """Halve (by count) every bin whose curvature bias exceeds `tol`, until none does (a
    bin of one siren has none)."""
    for _ in range(64):
        bias = _bin_bias(curvature, b)
        ends = np.append(b.starts[1:], z.size)
        split = (bias > tol) & (ends - b.starts > 1)
        if not split.any():
            return b
        mids = (b.starts[split] + ends[split]) // 2
        b = bin_sirens(z, ys, ss, 0, starts=np.union1d(b.starts, mids))
    return b


def fit_gp(
    z,
    y,
    sigma,
    *,
    kernel: str = "squared_exponential",
    mean=None,
    n_starts: int = 4,
    method: str = "auto",
    n_bins: int = DEFAULT_BINS,
) -> GPFit:
    """Train a GP on data y(z) with 1-sigma errors `sigma` (any units; e.g. d_L in Mpc).

    Starts: GaPP's guess (sigma_f = (max y - min y)/2, l = (max z - min z)/2) and
    `n_starts - 1` others spread by factors of 3 in l and 2 in sigma_f; the best optimum
    is kept and all are reported in `starts`.

    `method`: "dense" (every datum an observation, O(N^3)), "binned" (`n_bins` bins of
    equal count to start, each halved while its curvature bias exceeds `BINNED_BIAS_TOL`
    of its own error; see the module docstring) or "auto" (dense up to `DENSE_MAX` data).
    """
    require_x64("jaxsiren.fit_gp")
    if kernel not in KERNELS:
        raise ValueError(f"kernel must be one of {sorted(KERNELS)}, got {kernel!r}")
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    # The data are prepared on the host (numpy): only the training itself is compiled.
    z, y, sigma = (np.asarray(a, dtype=float) for a in (z, y, sigma))
    if not (z.shape == y.shape == sigma.shape and z.ndim == 1 and z.size >= 3):
        raise ValueError(
            f"z, y and sigma must be 1-D of one length >= 3, got {z.shape}, {y.shape}, {sigma.shape}"
        )
    if not np.all(sigma > 0):
        raise ValueError("sigma must be > 0 for every datum")
    scale = float(np.max(np.abs(y)))
    ys = (y if mean is None else y - np.asarray(mean(z))) / scale
    ss = sigma / scale
    binned = method == "binned" or (method == "auto" and z.size > DENSE_MAX)
    if not binned:
        return _fit(z, ys, ss, None, scale, kernel, mean, n_starts, z.size)
    if not 2 <= n_bins <= z.size:
        raise ValueError(f"n_bins must be in [2, {z.size}] (the number of data), got {n_bins}")
    # Train on equal-count bins; halve the bins whose neglected curvature (from the
    # trained GP's f'') exceeds BINNED_BIAS_TOL of their own error; retrain; repeat.
    b = bin_sirens(z, ys, ss, n_bins)

    def train(bins):
        return _fit(*(np.asarray(a) for a in _observations(bins)), scale, kernel, mean, n_starts, z.size)

    for _ in range(4):
        fit = train(b)
        curvature = _curvature_table(fit, z)
        finer = _split(z, ys, ss, b, curvature, BINNED_BIAS_TOL)
        if finer.starts.size == b.starts.size:
            break
        b = finer
    else:
        fit = train(b)
        curvature = _curvature_table(fit, z)
    return eqx.tree_at(lambda f: f.compression_bias, fit, float(_bin_bias(curvature, b).max()))


def _fit(z, ys, ss, flags, scale, kernel, mean, n_starts, n_data) -> GPFit:
    """Train from `n_starts` starts on observations (values, and slopes where `flags`)."""
    values = np.asarray(ys if flags is None else ys[~flags])
    z_values = np.asarray(z if flags is None else z[~flags])
    guess = np.array(
        [np.log((values.max() - values.min()) / 2), np.log((z_values.max() - z_values.min()) / 2)]
    )
    factors = [(0.0, 0.0), (np.log(2.0), np.log(3.0)), (-np.log(2.0), -np.log(3.0)), (0.0, np.log(9.0))]
    rows = []
    for da, dl in (factors * (1 + n_starts // 4))[:n_starts]:
        init = guess + np.array([da, dl])
        value, nll = _train(z, ys, ss, init, kernel, flags)
        rows.append([float(init[0]), float(init[1]), float(nll), float(value[0]), float(value[1])])
    rows = np.array(rows)
    ok = np.isfinite(rows[:, 2])
    if not ok.any():
        raise RuntimeError("GP training failed from every start (non-finite likelihood)")
    best = rows[np.nanargmin(np.where(ok, rows[:, 2], np.inf))]
    return GPFit(
        z=jax.device_put(z), y=jax.device_put(ys), sigma=jax.device_put(ss), scale=scale,
        log_amp=jax.device_put(best[3]), log_scale=jax.device_put(best[4]),
        starts=rows[:, :3], kernel=kernel, mean=mean, n_data=int(n_data),
        is_derivative=None if flags is None else jax.device_put(flags),
    )  # fmt: skip


class Reconstruction(eqx.Module):
    """Joint posterior of f and f' on a grid: means and the (2M, 2M) covariance [f..., f'...]."""

    z: jax.Array
    f: jax.Array
    df: jax.Array
    cov: jax.Array

    @property
    def sigma_f(self):
        m = self.z.shape[0]
        return jnp.sqrt(jnp.diag(self.cov)[:m])

    @property
    def sigma_df(self):
        m = self.z.shape[0]
        return jnp.sqrt(jnp.diag(self.cov)[m:])

    @property
    def cov_f_df(self):
        """cov(f(z), f'(z)) at each grid point."""
        m = self.z.shape[0]
        return jnp.diag(self.cov[:m, m:])


def reconstruct(fit: GPFit, z_grid, derivative: bool = True) -> Reconstruction:
    """Predict f (and f') on `z_grid` in the data's units, with the joint covariance."""
    zg = z_grid if isinstance(z_grid, jax.Array) else jax.device_put(np.asarray(z_grid, dtype=float))
    mu, cov = _predict(
        fit.log_amp, fit.log_scale, fit.z, fit.sigma, fit.y, fit.is_derivative, zg, np.float64(fit.scale),
        fit.kernel, fit.mean, derivative,
    )  # fmt: skip
    m = zg.shape[0]
    return Reconstruction(z=zg, f=mu[:m], df=mu[m:], cov=cov)


@jit
def _predict(log_amp, log_scale, z, sigma, y, flags, zg, scale, kernel, mean, derivative):
    """(mean, covariance) of (f, f') on zg, in data units: one compiled program (called
    eagerly, tinygp's conditioning would be hundreds of small ones, compiled every run)."""
    m = zg.shape[0]
    gp = _build(log_amp, log_scale, z, sigma, kernel, True, flags)
    if derivative:
        x_test = (jnp.concatenate([zg, zg]), jnp.concatenate([jnp.zeros(m, bool), jnp.ones(m, bool)]))
    else:
        x_test = (zg, jnp.zeros(m, bool))
    # A tiny predictive diagonal (tinygp's default is sqrt(eps) ~ 1.5e-8, white noise that
    # would swamp finite differences of posterior draws); 1e-12 keeps the matrix PD.
    cond = gp.condition(y, x_test, diag=1e-12 * jnp.exp(2 * log_amp)).gp
    mu, cov = cond.loc, cond.covariance
    if not derivative:
        mu = jnp.concatenate([mu, jnp.zeros(m)])
        cov = jax.scipy.linalg.block_diag(cov, jnp.zeros((m, m)))
    mu, cov = mu * scale, cov * scale**2
    if mean is not None:
        mean_f = mean(zg)
        mean_df = jax.vmap(jax.grad(lambda x: mean(x)))(zg)
        mu = mu + jnp.concatenate([mean_f, mean_df])
    return mu, cov


def _hubble(stacked, z):
    m = z.shape[0]
    dl, ddl = stacked[:m], stacked[m:]
    return C_KM_S * (1 + z) ** 2 / ((1 + z) * ddl - dl)


class HubbleReconstruction(eqx.Module):
    z: jax.Array
    H: jax.Array
    """H(z) [km/s/Mpc]."""
    sigma: jax.Array
    """1-sigma error propagated linearly through the joint (d_L, d_L') covariance."""
    cov: jax.Array
    """(M, M) covariance of H across the grid."""


@jit
def hubble_from_distances(rec: Reconstruction) -> HubbleReconstruction:
    """H(z) = c(1+z)^2/((1+z) d_L' - d_L) with linear error propagation (jacfwd), d_L in Mpc."""
    stacked = jnp.concatenate([rec.f, rec.df])
    jac = jax.jacfwd(_hubble)(stacked, rec.z)
    cov = jac @ rec.cov @ jac.T
    return HubbleReconstruction(z=rec.z, H=_hubble(stacked, rec.z), sigma=jnp.sqrt(jnp.diag(cov)), cov=cov)


def hubble_by_sampling(key, rec: Reconstruction, n_samples: int = 4000):
    """Mean and standard deviation of H(z) over draws of the joint (d_L, d_L') posterior."""
    m = rec.z.shape[0]
    chol = jnp.linalg.cholesky(rec.cov + 1e-12 * jnp.max(jnp.diag(rec.cov)) * jnp.eye(2 * m))
    draws = jnp.concatenate([rec.f, rec.df]) + jax.random.normal(key, (n_samples, 2 * m)) @ chol.T
    h = jax.vmap(lambda s: _hubble(s, rec.z))(draws)
    return jnp.mean(h, axis=0), jnp.std(h, axis=0)


def hubble_direct(rec: Reconstruction) -> HubbleReconstruction:
    """For a GP trained on H(z) itself (OHD): its f is H."""
    m = rec.z.shape[0]
    cov = rec.cov[:m, :m]
    return HubbleReconstruction(z=rec.z, H=rec.f, sigma=jnp.sqrt(jnp.diag(cov)), cov=cov)


def first_crossing(z, g) -> float:
    """The first z where g changes sign (g sampled on z): the root of the linear
    interpolant of g in that interval (exact, no iteration); NaN if g never changes sign."""
    z, g = np.asarray(z, dtype=float), np.asarray(g, dtype=float)
    idx = np.nonzero(np.sign(g[1:]) != np.sign(g[:-1]))[0]
    if idx.size == 0:
        return float("nan")
    i = int(idx[0])
    if g[i] == 0.0:
        return float(z[i])
    # g[i] and g[i + 1] have opposite signs (or g[i + 1] = 0), so the denominator is not 0.
    return float(z[i] - g[i] * (z[i + 1] - z[i]) / (g[i + 1] - g[i]))


def depth_of_precision(h: HubbleReconstruction, target: float = 0.1, z_from: float | None = None) -> float:
    """The redshift up to which H(z) is reconstructed to better than `target` (paper: 10%).

    Definition: the first *upward* crossing of sigma_H/H through `target` after the
    reconstruction has come inside the data, i.e. after the first grid point at
    z >= `z_from` (the lowest datum; default the grid's start) where sigma_H/H < target.
    Below the lowest event the GP extrapolates and sigma_H/H can exceed the target near
    z = 0; the downward crossing there is not the depth. NaN if sigma_H/H never gets below
    `target` in the data; the grid's end if it stays below up to there (a lower bound).
    """
    z = np.asarray(h.z)
    g = np.asarray(h.sigma / h.H) - target
    z_from = z[0] if z_from is None else float(z_from)
    good = np.nonzero((z >= z_from) & (g < 0))[0]
    if good.size == 0:
        return float("nan")
    above = np.nonzero(g[good[0] :] >= 0)[0]
    if above.size == 0:
        return float(z[-1])
    j = int(good[0] + above[0])
    return first_crossing(z[j - 1 : j + 1], g[j - 1 : j + 1])


def departure_redshift(h: HubbleReconstruction, h_model, z_max: float | None = None, z_from=None) -> float:
    """The redshift beyond which the model H(z) stays outside the 1-sigma band (up to z_max).

    Brief excursions at low z, where a realisation grazes the band's edge, do not count:
    this is the last entry into "outside" before z_max (default: the 10%-precision depth
    `depth_of_precision(h, z_from=z_from)`, or the grid's end). NaN if the model is inside
    the band at z_max.
    """
    z = np.asarray(h.z)
    z_max = depth_of_precision(h, z_from=z_from) if z_max is None else z_max
    z_max = z[-1] if not np.isfinite(z_max) else z_max
    g = np.abs(np.asarray(h_model) - np.asarray(h.H)) - np.asarray(h.sigma)
    keep = z <= z_max
    z, g = z[keep], g[keep]
    if g.size == 0 or g[-1] <= 0:
        return float("nan")
    inside = np.nonzero(g <= 0)[0]
    if inside.size == 0:
        return float(z[0])
    i = int(inside[-1])
    return first_crossing(z[i : i + 2], g[i : i + 2])


def load_ohd() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The 36 H(z) measurements of Yu, Ratra & Wang 2018 (z, H, sigma_H in km/s/Mpc).

    Shipped as ``jaxsiren/data/ohd_yu2018.csv`` with its provenance header (31 cosmic
    chronometers + 5 BAO; the 5 BAO rows come from a single public copy).
    """
    text = resources.files("jaxsiren").joinpath("data", "ohd_yu2018.csv").read_text()
    rows = [line.split(",")[:3] for line in text.splitlines() if line and not line.startswith("#")]
    table = np.array(rows[1:], dtype=float)  # rows[0] is the column header
    return table[:, 0], table[:, 1], table[:, 2]
