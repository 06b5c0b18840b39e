import importlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import integrate

import jaxsiren as js

inference = importlib.import_module("jaxsiren.analysis.inference")

TRUE = js.FlatLambdaCDM(H0=67.8, Om=0.308)


def synthetic(seed, n=300, frac=0.05):
    rng = np.random.default_rng(seed)
    z = rng.uniform(0.05, 3.0, n)
    dl = np.asarray(js.luminosity_distance(TRUE, z))
    sigma = frac * dl
    return z, dl + sigma * rng.normal(size=n), sigma


def test_fisher_derivatives():
    z, _, sigma = synthetic(0)
    fim = inference.cosmology_fisher(TRUE, z, sigma)
    dl = np.asarray(js.luminosity_distance(TRUE, z))
    # d d_L/d H0 = -d_L/H0 exactly (d_L is proportional to 1/H0).
    assert float(fim[0, 0]) == pytest.approx(np.sum((dl / 67.8) ** 2 / sigma**2), rel=1e-12)
    # d d_L/d Om against central finite differences (step 1e-6: error ~1e-12 relative).
    h = 1e-6
    up = np.asarray(js.luminosity_distance(js.FlatLambdaCDM(67.8, 0.308 + h), z))
    dn = np.asarray(js.luminosity_distance(js.FlatLambdaCDM(67.8, 0.308 - h), z))
    d_om = (up - dn) / (2 * h)
    assert float(fim[1, 1]) == pytest.approx(np.sum(d_om**2 / sigma**2), rel=1e-8)
    assert float(fim[0, 1]) == pytest.approx(np.sum(-dl / 67.8 * d_om / sigma**2), rel=1e-8)


def test_w0wa_fisher_and_subsets():
    z, _, sigma = synthetic(1)
    w = js.FlatW0WaCDM(H0=67.8, Om=0.308, w0=-1.0, wa=0.0)
    f4 = inference.cosmology_fisher(w, z, sigma, params=("H0", "Om", "w0", "wa"))
    f2 = inference.cosmology_fisher(TRUE, z, sigma)
    np.testing.assert_allclose(f4[:2, :2], f2, rtol=1e-12)
    assert f4.shape == (4, 4)
    assert bool(jnp.all(jnp.isfinite(inference.fisher_sigmas(w, z, sigma, ("H0", "Om", "w0")))))
    sub = inference.subset_errors(jax.random.key(0), TRUE, z, sigma, sizes=(100, 200, 300), n_resample=8)
    # The full set is every permutation's last subset: all resamples agree there.
    full = np.asarray(inference.fisher_sigmas(TRUE, z, sigma))
    np.testing.assert_allclose(sub.sigmas[:, -1], np.broadcast_to(full, (8, 2)), rtol=1e-10)
    # sigma ∝ N^(-1/2) exactly for sigma = a/sqrt(N):
    n = inference.events_for_precision([100, 400], np.array([0.02, 0.01]))
    assert float(n) == pytest.approx(400.0, rel=1e-12)
    with pytest.raises(ValueError, match="not fields"):
        inference.cosmology_fisher(TRUE, z, sigma, params=("w0",))


def test_fast_distance_model():
    # Against scipy quad (relative 1e-13) over z in (0, 20], with wide gaps at the top
    # (split into pieces) and ties: the scheme's measured error is <= 8e-13 (inference.py).
    z = np.concatenate([np.random.default_rng(2).uniform(0.001, 8.0, 500), [1e-4, 15.0, 20.0, 3.0, 3.0]])
    model = inference.distance_model(z)
    for h0, om, w0, wa in ((67.8, 0.308, -1.0, 0.0), (72.0, 0.99, -1.0, 0.0), (67.0, 0.3, -0.8, 0.4)):
        c = js.FlatW0WaCDM(h0, om, w0, wa)

        def efunc(t, om=om, w0=w0, wa=wa):  # CPL dark energy, written here independently
            dark = (1 + t) ** (3 * (1 + w0 + wa)) * np.exp(-3 * wa * t / (1 + t))
            return np.sqrt(om * (1 + t) ** 3 + (1 - om) * dark)

        ref = [integrate.quad(lambda t: 1 / efunc(t), 0, zz, epsabs=0, epsrel=1e-13)[0] for zz in z]
        expect = (1 + z) * js.constants.C_KM_S / h0 * np.array(ref)
        np.testing.assert_allclose(model(c), expect, rtol=2e-12)
    # Catalogs of one size, with other redshifts, share one shape (one compiled sampler).
    a, b = (inference.distance_model(np.random.default_rng(s).uniform(0.01, 3.0, 1000)) for s in (3, 4))
    assert a.nodes.shape == b.nodes.shape == (1256, 3)


@pytest.fixture(scope="module")
def posteriors():
    # Four synthetic data sets share one compiled sampler (same shapes).
    out = []
    for seed in range(4):
        z, d, s = synthetic(10 + seed)
        post = inference.sample_posterior(jax.random.key(seed), TRUE, z, d, s, n_warmup=400, n_samples=800)
        out.append((post, inference.fisher_sigmas(TRUE, z, s)))
    return out


def test_nuts_recovers_truth_and_matches_fisher(posteriors):
    pulls = []
    for post, fisher_sig in posteriors:
        assert post.converged and post.divergences == 0
        assert post.samples.shape == (4, 800, 2)
        # The NUTS width equals the Fisher error (linear model, Gaussian noise) to 10%:
        # 3200 draws with ESS > 1000 estimate a standard deviation to ~3%.
        np.testing.assert_allclose(post.std, fisher_sig, rtol=0.1)
        pulls.append((post.mean - np.array([67.8, 0.308])) / post.std)
        lo, hi = post.interval68.T
        assert np.all(lo < post.mean) and np.all(post.mean < hi)
    # Coverage: all 8 pulls within 3 sigma (a correct sampler fails this 2% of the time).
    assert np.max(np.abs(pulls)) < 3.0
    d = posteriors[0][0].to_arviz_dict()
    assert d["posterior"]["H0"].shape == (4, 800)


def test_chains_export_opens_in_arviz(posteriors, tmp_path):
    post = posteriors[0][0]
    path = tmp_path / "chains.npz"
    inference.write_chains(post, path)
    back = inference.read_chains(path)
    np.testing.assert_array_equal(back["H0"], post.samples[..., 0])
    az = pytest.importorskip("arviz")
    idata = az.from_dict(posterior=back)
    assert idata.posterior["Om"].shape == (4, 800)


def test_kde_credible_regions_hold_their_mass():
    from jaxsiren.study import plotting

    # Correlated Gaussian samples. The KDE is the Gaussian convolved with its kernel, i.e.
    # N(mu, (1 + h^2) Sigma) with h^2 = n^(-1/3) (Scott), so its 68% / 95% regions hold
    # 1 - exp(-(1 + h^2) c/2) of fresh samples (c the chi^2_2 quantiles 2.279, 5.991):
    # 70.2% and 95.9% for n = 4000. Tolerance 2 points: binomial noise of 4000 fresh draws
    # (0.7) plus the 80-point grid's level quantisation.
    rng = np.random.default_rng(0)
    cov = np.array([[1.0, 0.6], [0.6, 0.5]])
    n = 4000
    s = rng.multivariate_normal([67.8, 0.3], cov * 1e-2, size=n)
    x, y, dens = plotting.kde_2d(s)
    levels = plotting.credible_levels(dens)
    fresh = rng.multivariate_normal([67.8, 0.3], cov * 1e-2, size=n)
    ix = np.clip(np.rint((fresh[:, 0] - x[0]) / (x[1] - x[0])).astype(int), 0, x.size - 1)
    iy = np.clip(np.rint((fresh[:, 1] - y[0]) / (y[1] - y[0])).astype(int), 0, y.size - 1)
    inside = [np.mean(dens[ix, iy] >= lv) for lv in levels]
    h2 = n ** (-1 / 3)
    for frac, c in zip(inside, (2.2788, 5.9915), strict=True):
        assert frac == pytest.approx(1 - np.exp(-(1 + h2) * c / 2), abs=0.02)


def test_unconverged_chains_are_flagged():
    # Four chains, each a stationary AR(1) series (correlation 0.5) about its own value,
    # the values 2 sigma apart: chains that never met, R-hat ~2.3. The same series about
    # one value mix: R-hat 1.003 (seeds 0-4: <= 1.007). Shape (4, 800, 2), as the NUTS runs
    # above, whose diagnostics program this shares.
    rng = np.random.default_rng(0)
    noise = rng.normal(size=(4, 800, 2))
    ar = np.zeros_like(noise)
    for t in range(1, 800):
        ar[:, t] = 0.5 * ar[:, t - 1] + np.sqrt(1 - 0.5**2) * noise[:, t]
    centre, scale = np.array([67.8, 0.308]), np.array([1.0, 0.01])
    apart = centre + scale * (ar + 2.0 * np.arange(4)[:, None, None])
    with pytest.warns(RuntimeWarning, match="did not converge"):
        post = inference.Posterior.from_chains(("H0", "Om"), apart, 0, centre)
    assert not post.converged and np.all(post.rhat > 1.5)
    mixed = inference.Posterior.from_chains(("H0", "Om"), centre + scale * ar, 0, centre)
    assert mixed.converged and np.all(mixed.rhat < 1.01)
    np.testing.assert_allclose(mixed.std, scale, rtol=0.1)  # ~1,070 effective draws: ~2% error
    with pytest.raises(ValueError, match="n_chains >= 2"):
        inference.Posterior.from_chains(("H0", "Om"), apart[:1], 0, centre)


def test_kde_equals_scipy_gaussian_kde():
    from scipy.stats import gaussian_kde

    from jaxsiren.study import plotting

    # scipy's default bandwidth is Scott's, the kernel covariance n^(-1/3) times the
    # samples', as ours: the same function, summed another way (scipy solves with the
    # covariance; we whiten and sum squared differences). Agreement 1e-9 relative where the
    # density is above 1e-6 of its peak; far out both sum exponentials below 1e-300 whose
    # rounding differs, which the cut leaves out.
    rng = np.random.default_rng(1)
    s = rng.multivariate_normal([67.8, 0.3], np.array([[1.0, 0.6], [0.6, 0.5]]) * 1e-2, size=1500)
    x, y, dens = plotting.kde_2d(s, n_grid=40)
    gx, gy = np.meshgrid(x, y, indexing="ij")
    ref = gaussian_kde(s.T)(np.stack([gx.ravel(), gy.ravel()])).reshape(dens.shape)
    keep = ref > 1e-6 * ref.max()
    np.testing.assert_allclose(dens[keep], ref[keep], rtol=1e-9)
