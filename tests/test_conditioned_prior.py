"""The inclination prior conditioned on redshift: the pooled prior is its mixture, nearby
events are seen further off axis, and only the conditioned prior recovers H0 without bias
from GRB-selected catalogs (the pooled one fails the same check)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsiren.sirens.conditioned_prior import Z_EDGES, redshift_bin
from jaxsiren.sirens.error_budget import lensing_error
from jaxsiren.study import assemble, config

CFG = config.Configuration(
    "r", network="ET+CE", jet="power-law-salafia2023", instrument="Fermi-GBM", prior="implied"
)


@pytest.fixture(scope="module")
def joint():
    return assemble.joint_rates_of(CFG, 16384)


def test_pooled_prior_is_the_mixture_of_the_binned_ones(joint):
    """Sum over bins of weight x density = the pooled density (the same node sums, split by
    redshift), and the weights sum to 1; nearby joint events are seen further off axis
    (mean iota falls with z: > 5 deg below z = 0.1, < 2.5 deg beyond z = 0.5)."""
    pz = joint.prior_by_z
    assert pz.weights.sum() == pytest.approx(1.0, rel=1e-12)
    iota = np.asarray(joint.prior.iota)
    pooled = np.exp(np.asarray(joint.prior.log_density))
    pooled /= np.trapezoid(pooled, iota)
    mix = np.zeros_like(iota)
    for w, p in zip(pz.weights, pz.priors, strict=True):
        d = np.exp(np.asarray(p.log_density))
        mix += w * d / np.trapezoid(d, iota)
    # Bins below MIN_BIN_WEIGHT carry the pooled prior: their share of the error, < 1e-3 x 15.
    np.testing.assert_allclose(mix, pooled, atol=2e-2 * pooled.max())
    edges = np.asarray(Z_EDGES)
    near, far = (
        pz.mean_iota_deg[edges[1:] <= 0.1],
        pz.mean_iota_deg[(edges[:-1] >= 0.5) & (pz.weights > 0.01)],
    )
    assert np.all(near > 5.0) and np.all(far < 2.5)
    assert redshift_bin(0.0) == 0 and redshift_bin(1e9) == len(Z_EDGES) - 2


def _catalog(joint, key, n):
    """n GRB-selected events, resampled from the joint events in proportion to their weight."""
    ev = joint.events
    p = ev.weight / ev.weight.sum()
    pick = np.asarray(jax.random.choice(key, p.shape[0], (n,), p=jnp.asarray(p)))
    return ev.z[pick], np.asarray(ev.params.dl)[pick], np.asarray(ev.params.v)[pick], ev.fisher[pick]


N_NODES = 96


def _h0_posterior_mean(log_prior, z, dl, d_hat, v_hat, fim, grid):
    """Posterior mean of H0/H0_true on `grid` (flat prior; Om at its truth, the bias in
    question being H0's) from each event's likelihood of its (d_L, v) estimate (d_hat,
    v_hat): Gaussian with covariance F^-1 plus the lensing variance on d_L, v marginalised
    over the event's prior (`log_prior(iota, z)` on 96 Gauss-Legendre nodes in iota).
    d_L(z; H0) = d_L(z; H0_true) / (H0/H0_true) exactly in flat Lambda-CDM at fixed Om."""
    x, w = np.polynomial.legendre.leggauss(N_NODES)
    top = np.radians(40.0)  # every bin's prior is < 1e-6 of its peak beyond 40 deg
    iota, w = 0.5 * top * (x + 1.0), 0.5 * top * w
    v = np.cos(iota)
    cov = np.linalg.inv(fim)
    cov[:, 0, 0] += np.asarray(lensing_error(z, dl)) ** 2
    prec = np.linalg.inv(cov)
    total = np.zeros(len(grid))
    for lo in range(0, len(z), 512):
        sl = slice(lo, lo + 512)
        lp = log_prior(iota[None, :].repeat(len(z[sl]), 0), z[sl]) + np.log(w)  # (n, m)
        dd = d_hat[sl, None] - dl[sl, None] / grid[None, :]  # (n, g)
        dv = v_hat[sl, None] - v[None, :]  # (n, m)
        p = prec[sl]
        d3, v3 = dd[:, :, None], dv[:, None, :]
        q = (
            p[:, 0, 0, None, None] * d3**2
            + 2 * p[:, 0, 1, None, None] * d3 * v3
            + p[:, 1, 1, None, None] * v3**2
        )
        a = lp[:, None, :] - 0.5 * q
        top_a = a.max(-1, keepdims=True)
        total += np.sum(np.log(np.exp(a - top_a).sum(-1)) + top_a[..., 0], 0)
    post = np.exp(total - total.max())
    return float(np.trapezoid(post * grid, grid) / np.trapezoid(post, grid))


def _pooled(joint):
    """ln p(iota) of the pooled prior, normalised, as a function of (iota, z) ignoring z."""
    norm = np.trapezoid(np.exp(np.asarray(joint.prior.log_density)), np.asarray(joint.prior.iota))

    def log_density(iota, _z):
        return np.asarray(joint.prior.log_density_iota(iota, None)) - np.log(norm)

    return log_density


def test_noise_free_catalog_recovers_h0_only_with_the_conditioned_prior(joint):
    """8,192 GRB-selected events without noise: with the redshift-conditioned prior
    |dH0/H0| <= 0.1% (the issue's bound); with the pooled prior, too face-on for the nearby
    events, the miss is larger, so the check can fail. (Measured: -0.005% against -0.19%.)"""
    z, dl, v, fim = _catalog(joint, jax.random.key(3), 8192)
    pz = joint.prior_by_z
    pooled = _pooled(joint)
    grid = np.linspace(0.99, 1.01, 201)  # 0.01% apart: a quarter of the catalog's width
    shifts = {name: _h0_posterior_mean(lp, z, dl, dl, v, fim, grid) - 1.0
              for name, lp in (("conditioned", pz.log_density_at), ("pooled", pooled))}  # fmt: skip
    assert abs(shifts["conditioned"]) <= 1e-3, shifts
    assert abs(shifts["pooled"]) > 1e-3, shifts


def test_noisy_catalogs_recover_h0_within_their_monte_carlo_error(joint):
    """100 catalogs of 200 noisy events: each event's (d_L, v) estimate drawn about the truth
    from its Fisher block and its lensing scatter. The mean posterior H0 over the catalogs
    lies within 2 sigma of the truth, sigma being the Monte Carlo error of that mean, with
    the conditioned prior; the pooled prior, on the same catalogs, lies beyond 2 sigma.
    (Measured: +0.006 +- 0.012% against -0.18 +- 0.013%.)"""
    pz = joint.prior_by_z
    pooled = _pooled(joint)
    rng = np.random.default_rng(7)
    grid = np.linspace(0.97, 1.03, 121)  # 0.05% apart: a fifth of one catalog's width
    means = {"conditioned": [], "pooled": []}
    for c in range(100):
        z, dl, v, fim = _catalog(joint, jax.random.key(100 + c), 200)
        cov = np.linalg.inv(fim)
        cov[:, 0, 0] += np.asarray(lensing_error(z, dl)) ** 2
        noise = np.einsum("nij,nj->ni", np.linalg.cholesky(cov), rng.standard_normal((len(z), 2)))
        for name, lp in (("conditioned", pz.log_density_at), ("pooled", pooled)):
            means[name].append(_h0_posterior_mean(lp, z, dl, dl + noise[:, 0], v + noise[:, 1], fim, grid))
    for name, m in means.items():
        shifts = np.asarray(m) - 1.0
        inside = abs(shifts.mean()) <= 2.0 * shifts.std(ddof=1) / np.sqrt(len(shifts))
        assert inside == (name == "conditioned"), (name, shifts.mean(), shifts.std())


def test_implied_prior_catalog_analyses_each_event_with_its_redshift_prior(joint):
    """A GRB-selected catalog with prior "implied" gives each event the d_L error of its own
    redshift bin's prior (checked one event at a time against `distance_error`), not the
    pooled one's."""
    from jaxsiren.sirens.distance_errors import distance_error
    from jaxsiren.study import pipeline

    cat = pipeline.simulate(CFG.replace(n_events=12), implied=joint)
    pz = joint.prior_by_z
    fim = np.stack([np.stack([cat.fisher_dl_dl, cat.fisher_dl_v], -1),
                    np.stack([cat.fisher_dl_v, cat.fisher_v_v], -1)], -2)  # fmt: skip
    own, pooled = [], []
    for n in range(len(cat.z)):
        args = fim[n : n + 1], cat.dl[n : n + 1], cat.v[n : n + 1]
        own.append(float(distance_error(*args, pz.priors[redshift_bin(cat.z[n])]).sigma[0]))
        pooled.append(float(distance_error(*args, joint.prior).sigma[0]))
    # The same function on the same block: equal to rounding (batched against one at a time).
    np.testing.assert_allclose(cat.sigma_inst, own, rtol=1e-10)
    assert np.max(np.abs(np.asarray(own) / np.asarray(pooled) - 1.0)) > 1e-3
