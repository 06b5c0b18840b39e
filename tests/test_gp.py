import importlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxsiren as js

gp = importlib.import_module("jaxsiren.analysis.gp")


def smooth(x):
    return np.sin(1.3 * x) + 0.3 * x


def dsmooth(x):
    return 1.3 * np.cos(1.3 * x) + 0.3


@pytest.fixture(scope="module")
def fits():
    # Eight data sets from a known smooth function with known heteroscedastic noise.
    out = []
    for seed in range(8):
        rng = np.random.default_rng(seed)
        x = np.sort(rng.uniform(0.0, 5.0, 80))
        sig = 0.05 + 0.05 * rng.uniform(size=80)
        out.append((gp.fit_gp(x, smooth(x) + sig * rng.normal(size=80), sig, n_starts=2), x))
    return out


def test_coverage_of_f_and_derivative(fits):
    # Predicted 1-sigma bands contain the truth at the expected rate (68%): over 8 data
    # sets x 12 points, with correlated points, accept 50-85% for f and f'.
    zg = np.linspace(0.5, 4.5, 12)
    inside_f, inside_df = [], []
    for fit, _ in fits:
        rec = gp.reconstruct(fit, zg)
        inside_f.append(np.abs(np.asarray(rec.f) - smooth(zg)) < np.asarray(rec.sigma_f))
        inside_df.append(np.abs(np.asarray(rec.df) - dsmooth(zg)) < np.asarray(rec.sigma_df))
    assert 0.5 < np.mean(inside_f) < 0.85
    assert 0.5 < np.mean(inside_df) < 0.85
    # All within 4 sigma.
    for fit, _ in fits[:2]:
        rec = gp.reconstruct(fit, zg)
        assert np.max(np.abs(np.asarray(rec.df) - dsmooth(zg)) / np.asarray(rec.sigma_df)) < 4


def test_derivative_covariance_against_finite_differences_of_samples(fits):
    # Draw f on a fine grid from the posterior; finite differences of the draws must have
    # the predicted variance of f' and covariance with f (the kernel-derivative blocks).
    fit, _ = fits[0]
    h = 1e-3
    z0 = np.array([1.0, 2.5, 4.0])
    grid = np.sort(np.concatenate([z0 - h, z0, z0 + h]))
    rec_f = gp.reconstruct(fit, grid, derivative=False)
    m = grid.size
    chol = jnp.linalg.cholesky(rec_f.cov[:m, :m] + 1e-14 * jnp.eye(m))
    draws = rec_f.f + jax.random.normal(jax.random.key(0), (40_000, m)) @ chol.T
    d = (draws[:, 2::3] - draws[:, 0::3]) / (2 * h)
    f_mid = draws[:, 1::3]
    rec = gp.reconstruct(fit, z0)
    # 4e4 draws: a variance to ~1% (sampling) and the FD error O(h^2) ~ 1e-6.
    np.testing.assert_allclose(jnp.var(d, axis=0), rec.sigma_df**2, rtol=0.04)
    cov = jnp.mean((d - d.mean(0)) * (f_mid - f_mid.mean(0)), axis=0)
    np.testing.assert_allclose(cov, rec.cov_f_df, atol=0.04 * float(jnp.max(rec.sigma_f * rec.sigma_df)))


def test_hubble_from_noiseless_lcdm_distances():
    cosmo = js.FlatLambdaCDM(H0=67.8, Om=0.308)
    z = np.linspace(0.02, 3.0, 150)
    dl = np.asarray(js.luminosity_distance(cosmo, z))
    fit = gp.fit_gp(z, dl, 1e-6 * dl + 1e-3, n_starts=1)
    zg = np.linspace(0.1, 2.9, 30)
    h = gp.hubble_from_distances(gp.reconstruct(fit, zg))
    # Noise 1e-6 relative: the reconstruction is the interpolant, H to ~1e-4.
    np.testing.assert_allclose(h.H, js.hubble_parameter(cosmo, zg), rtol=5e-4)


def test_sampling_agrees_with_linear_propagation():
    cosmo = js.FlatLambdaCDM(H0=67.8, Om=0.308)
    rng = np.random.default_rng(5)
    z = np.sort(rng.uniform(0.05, 3.0, 300))
    dl = np.asarray(js.luminosity_distance(cosmo, z))
    sig = 0.02 * dl
    fit = gp.fit_gp(z, dl + sig * rng.normal(size=z.size), sig, n_starts=1)
    zg = np.linspace(0.2, 1.5, 14)
    rec = gp.reconstruct(fit, zg)
    h = gp.hubble_from_distances(rec)
    mean, std = gp.hubble_by_sampling(jax.random.key(1), rec, n_samples=20_000)
    # Where sigma_H/H is a few percent, linear propagation is exact to second order:
    # 2e4 draws estimate a std to 0.5%; 5% allows for the non-linearity.
    assert float(jnp.max(h.sigma / h.H)) < 0.1
    np.testing.assert_allclose(std, h.sigma, rtol=0.05)
    np.testing.assert_allclose(mean, h.H, rtol=0.01)


def test_crossings_and_ohd():
    z = np.linspace(0, 4, 41)
    assert gp.first_crossing(z, z - 1.234) == pytest.approx(1.234, abs=1e-9)
    assert np.isnan(gp.first_crossing(z, z + 1))
    # A curved g: the root of its chord between z = 1.4 and 1.5 (1.96 and 2.25 against 2).
    assert gp.first_crossing(z, z**2 - 2) == pytest.approx(1.4 + 0.1 * 0.04 / 0.29, rel=1e-12)
    assert gp.first_crossing(z, np.where(z < 2.0, -1.0, 0.0)) == pytest.approx(2.0, rel=1e-12)
    oz, oh, os = gp.load_ohd()
    assert oz.size == 36 and oz.min() == pytest.approx(0.07) and oz.max() == pytest.approx(2.36)
    assert np.all(os > 0) and oh[0] == pytest.approx(69.0)


def test_bad_inputs():
    with pytest.raises(ValueError, match="kernel"):
        gp.fit_gp([0, 1, 2], [1, 2, 3], [1, 1, 1], kernel="exponential")
    with pytest.raises(ValueError, match="sigma must be > 0"):
        gp.fit_gp([0, 1, 2], [1, 2, 3], [1, 0, 1])
    with pytest.raises(ValueError, match="1-D"):
        gp.fit_gp([0, 1], [1, 2], [1, 1])


def test_depth_is_the_upward_crossing_inside_the_data():
    # sigma_H/H: 13.4% at z = 0 (extrapolation below the lowest event at z = 0.2), under 10%
    # inside the data, back above 10% at z = 3 (the depth), as preset A with seed 4 was.
    z = np.linspace(0.0, 4.0, 401)
    rel = 0.06 + 0.074 * np.exp(-z / 0.05) + 0.04 * ((z - 1.0) / 2.0) ** 2 * (z > 1.0)
    h = gp.HubbleReconstruction(z=jnp.asarray(z), H=jnp.ones_like(z), sigma=jnp.asarray(rel), cov=None)
    assert rel[0] > 0.1
    assert gp.depth_of_precision(h, z_from=0.2) == pytest.approx(3.0, abs=1e-6)
    # The old "first sign change" would have been the downward crossing near z = 0.
    assert gp.first_crossing(z, rel - 0.1) < 0.1
    assert np.isnan(gp.depth_of_precision(gp.HubbleReconstruction(z=h.z, H=h.H, sigma=h.sigma + 1, cov=None)))


def test_depth_on_a_catalog_whose_gp_is_poor_at_low_z():
    # No event below z = 0.6: the GP's H(z) is uncertain at z -> 0 (13%); the depth must
    # come from the upward crossing at high z, where the 8% distances run out (2.85).
    # 300 events, as in test_sampling_agrees_with_linear_propagation: one compiled fit.
    cosmo = js.FlatLambdaCDM(H0=67.8, Om=0.308)
    rng = np.random.default_rng(2)
    z = np.sort(rng.uniform(0.6, 3.0, 300))
    dl = np.asarray(js.luminosity_distance(cosmo, z))
    sig = 0.08 * dl
    fit = gp.fit_gp(z, dl + sig * rng.normal(size=z.size), sig, n_starts=1)
    zg = np.linspace(0.0, 3.0, 121)
    h = gp.hubble_from_distances(gp.reconstruct(fit, zg))
    rel = np.asarray(h.sigma / h.H)
    assert rel[0] > 0.1  # poor at z -> 0
    depth = gp.depth_of_precision(h, z_from=z.min())
    assert gp.first_crossing(zg, rel - 0.1) < z.min() < 2.5 < depth < 3.0
    np.testing.assert_array_less(rel[(zg > z.min()) & (zg < depth)], 0.1)


def test_binned_gp_agrees_with_the_dense_gp():
    # 300 sirens with catalog-like errors (2-4% of d_L).
    rng = np.random.default_rng(2)
    z = np.sort(rng.uniform(0.1, 3.0, 300))
    dl = np.asarray(js.luminosity_distance(js.FlatLambdaCDM(67.8, 0.308), z))
    sig = dl * (0.02 + 0.02 * z / 3)
    d = dl + sig * rng.normal(size=z.size)
    dense = gp.fit_gp(z, d, sig, method="dense", n_starts=1)
    binned = gp.fit_gp(z, d, sig, method="binned", n_starts=1)
    assert binned.z.shape[0] < z.size and binned.n_data == z.size
    assert 0 < binned.compression_bias <= gp.BINNED_BIAS_TOL
    grid = np.linspace(0.0, 3.0, 120)
    hd, hb = (gp.hubble_from_distances(gp.reconstruct(f, grid)) for f in (dense, binned))
    inside = (grid >= z.min()) & (grid <= z.max())
    ratio = np.asarray(hb.sigma / hb.H)[inside] / np.asarray(hd.sigma / hd.H)[inside]
    # The bar: sigma_H/H within 2% over the data range, the 10% depth within
    # 0.05; at a 1e-3 sigma bias per bin the measured difference is ~0.1% (catalog A: 0.06%).
    assert np.max(np.abs(ratio - 1)) < 0.02
    assert np.max(np.abs(np.asarray(hb.H - hd.H)[inside] / np.asarray(hd.sigma)[inside])) < 0.05
    depth = [gp.depth_of_precision(h, z_from=z.min()) for h in (hd, hb)]
    assert abs(depth[0] - depth[1]) < 0.05


def test_binning_is_exact_for_bins_without_spread():
    # Sufficiency: the binned value and slope carry everything the sirens of a bin say
    # about f and f' at its centre, up to the curvature inside the bin. Shrinking every
    # bin's spread by 10 must shrink the difference from the dense GP by ~100.
    rng = np.random.default_rng(0)
    centres = np.repeat(np.linspace(0.1, 3.0, 60), 4)
    jitter = rng.uniform(-0.025, 0.025, centres.size)
    grid = np.linspace(0.2, 2.9, 40)
    diffs = []
    for shrink in (1.0, 0.1):
        z = centres + shrink * jitter
        y, s = smooth(z) + 0.05 * rng.normal(size=z.size), np.full(z.size, 0.05)
        kw = dict(scale=1.0, log_amp=jnp.asarray(0.0), log_scale=jnp.asarray(0.0), starts=np.zeros((1, 3)),
                  kernel="squared_exponential")  # fmt: skip
        dense = gp.GPFit(z=jnp.asarray(z), y=jnp.asarray(y), sigma=jnp.asarray(s), **kw)
        b = gp.bin_sirens(z, y, s, 0, starts=np.arange(0, z.size, 4))
        zb, yb, sb, flags = (jnp.asarray(a) for a in gp._observations(b))
        binned = gp.GPFit(z=zb, y=yb, sigma=sb, is_derivative=flags, **kw)
        rd, rb = gp.reconstruct(dense, grid), gp.reconstruct(binned, grid)
        diffs.append(float(jnp.max(jnp.abs(rb.sigma_df / rd.sigma_df - 1))))
    assert diffs[0] < 1e-2 and 50 < diffs[0] / diffs[1] < 200, diffs


@pytest.mark.parametrize("binned", [False, True])
def test_training_likelihood_and_its_gradient(binned):
    # The training objective's own derivative rule (gp._gaussian_nll) against autodiff
    # through tinygp's Cholesky and against central differences, for value observations
    # and for the binned method's value + slope observations (DerivativeKernel).
    rng = np.random.default_rng(3)
    z = np.sort(rng.uniform(0.0, 5.0, 120))
    sig = 0.05 + 0.05 * rng.uniform(size=z.size)
    y = smooth(z) + sig * rng.normal(size=z.size)
    flags = None
    if binned:
        zb, yb, sb, fb = gp._observations(gp.bin_sirens(z, y, sig, 20))
        z, y, sig, flags = (jnp.asarray(a) for a in (zb, yb, sb, fb))
    z, y, sig = (jnp.asarray(a) for a in (z, y, sig))
    p = jnp.array([0.2, 0.1])

    @jax.jit
    def ours(q):
        return gp._training_nll(q[0], q[1], z, y, sig, "squared_exponential", flags)

    @jax.jit
    def tinygp_nll(q):
        return -gp._build(q[0], q[1], z, sig, "squared_exponential", False, flags).log_probability(y)

    # The value is the same formula as tinygp's: agreement to rounding (1e-12 relative).
    np.testing.assert_allclose(float(ours(p)), float(tinygp_nll(p)), rtol=1e-12)
    # The gradient is a difference of terms ~N apart from a cancellation (tr K^-1 dK
    # against a^T dK a), computed once through an explicit inverse, once through
    # Cholesky's adjoint: float64 rounding times cond(K) (~1e6 here) gives ~1e-10; 1e-8.
    g = np.asarray(jax.grad(ours)(p))
    np.testing.assert_allclose(g, np.asarray(jax.grad(tinygp_nll)(p)), rtol=1e-8)
    # Forward mode (jacfwd) uses the same rule, its sums in another order: 1e-10. Central
    # differences with h = 1e-5 have a truncation error ~h^2 |f'''| ~ 1e-9 and rounding
    # ~1e-16 |f| / h ~ 1e-9: rtol 1e-6.
    np.testing.assert_allclose(np.asarray(jax.jacfwd(ours)(p)), g, rtol=1e-10)
    h = 1e-5
    fd = [(float(ours(p + h * e)) - float(ours(p - h * e))) / (2 * h) for e in np.eye(2)]
    np.testing.assert_allclose(g, fd, rtol=1e-6)
    # And the derivative in the data, a = K^-1 y.
    gy = jax.jit(jax.grad(gp._gaussian_nll, argnums=1))
    cov = gp._prior_kernel(p[0], p[1], z, "squared_exponential", False, flags)
    k = cov[0](cov[1], cov[1]) + jnp.diag(sig**2)
    np.testing.assert_allclose(np.asarray(gy(k, y)), np.linalg.solve(np.asarray(k), np.asarray(y)), rtol=1e-8)
