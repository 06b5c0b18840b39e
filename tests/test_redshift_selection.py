"""The likelihood of a GW + GRB-selected sample: the selection term ln p(z | detected,
cosmology) (its detection probability against the joint-rate sources, the exact d_L
scaling behind its table, its gradients, its score and Fisher matrix against GRB-selected
events, NUTS), and injection and recovery of H0 with it and the redshift-conditioned
inclination prior, where the pooled prior and the bare normalisation fail."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsiren.analysis.inference import cosmology_fisher, sample_posterior, with_values
from jaxsiren.cosmology import FlatLambdaCDM, luminosity_distance
from jaxsiren.sirens.error_budget import lensing_error
from jaxsiren.study import assemble, config

CFG = config.Configuration(
    "r", network="ET+CE", jet="power-law-salafia2023", instrument="Fermi-GBM", prior="implied"
)
COSMO = assemble.cosmology_of(CFG)


def _build(cosmo, **kw):
    """`redshift_selection_of` the configuration at `cosmo` (H0, Om)."""
    return assemble.redshift_selection_of(CFG.replace(H0=float(cosmo.H0), Om=float(cosmo.Om)), **kw)


@pytest.fixture(scope="module")
def sel():
    return _build(COSMO)


@pytest.fixture(scope="module")
def pool():
    """The joint-rate sources (16,384, another key, the hard SNR cut, 513 inclination
    nodes) and the GRB-selected events among them."""
    gs = assemble.gw_selection_of(CFG, 16384)
    return gs, assemble.joint_rates_of(CFG, 16384, selection=gs)


def _p_det(sel, cosmo, z):
    ev = sel.events(z)
    dl = luminosity_distance(cosmo, ev.z)
    return np.asarray(sel.detection_probability(ev.k, ev.t, jnp.log(ev.dl_fid / dl)))


def test_detection_probability_matches_the_joint_rate_sources(sel, pool):
    """P_det(z) of the table against the mean joint-detection probability of the
    joint-rate sources in redshift bins, and alpha against joint / all-sky mergers.
    Independent estimates of one quantity; the burst, whose probability depends on
    (z, d_L, v) alone, limits these events (the GW cut on 256 mergers barely enters), so
    they agree to the inclination grids' resolution and the table's 256 mergers: measured
    <= 0.5% per bin, 1.1% on alpha; the tolerance 3% leaves room for the bins' 26-1,600 sources."""
    gs, joint = pool
    # The events are the sources with a joint weight, in order; their z are distinct draws.
    src = np.argsort(gs.z)[np.searchsorted(np.sort(gs.z), joint.events.z)]
    efficiency = assemble.counterpart_of(CFG)[1].efficiency
    p_joint = np.zeros(gs.n_sources)
    p_joint[src] = joint.events.weight / gs.weight[src] * efficiency
    for lo, hi in ((0.05, 0.1), (0.1, 0.2), (0.3, 0.4), (0.8, 1.0)):
        inside = (gs.z >= lo) & (gs.z < hi)
        model = _p_det(sel, COSMO, gs.z[inside]).mean()
        assert model == pytest.approx(p_joint[inside].mean(), rel=0.03), (lo, hi)
    alpha = float(np.exp(sel.log_alpha(COSMO)))
    assert alpha == pytest.approx(joint.joint_rate_per_yr / joint.bns_rate_per_yr, rel=0.03)


OTHERS = [FlatLambdaCDM(H0=COSMO.H0 * 1.2, Om=COSMO.Om), FlatLambdaCDM(H0=COSMO.H0, Om=0.4)]


def test_table_at_another_cosmology_is_the_fiducial_one_rescaled():
    """At fixed z only d_L depends on the cosmology (SNR ~ 1/d_L, flux ~ 1/d_L^2): a table
    built at another cosmology (same key, so the same mergers; 32 redshift nodes and 64
    mergers, the identity holding for any) equals the fiducial table read at r = d_L(z; fiducial)/d_L(z;
    other), to the interpolation in ln r: measured <= 3.5e-4 where P_det > 1e-5 (the
    bound 1e-3; fainter nodes, ~1e-6 of the events, reach 2e-3). alpha agrees to the
    linearised merger rate's error, measured 1.1e-3 in ln alpha (bound 2e-3)."""
    fiducial = _build(COSMO, n_z=32, n_per_z=64)
    for other in OTHERS:
        built = _build(other, n_z=32, n_per_z=64)
        z = np.exp(np.asarray(built.ln_z))
        k = jnp.arange(z.size)
        own = np.asarray(built.detection_probability(k, jnp.zeros(z.size), jnp.zeros(z.size)))
        ln_r = jnp.log(luminosity_distance(COSMO, z) / luminosity_distance(other, z))
        read = np.asarray(fiducial.detection_probability(k, jnp.zeros(z.size), ln_r))
        seen = own > 1e-5
        np.testing.assert_allclose(read[seen], own[seen], rtol=1e-3)
        assert float(fiducial.log_alpha(other)) == pytest.approx(float(built.log_alpha(other)), abs=2e-3)


def test_selection_term_gradient_matches_central_differences(sel, central_differences):
    """d/d(H0, Om) of sum_n ln p(z_n | det) for 40 events: jacfwd through the Hermite
    interpolation, d_L and the linearised rate against central differences with
    relative steps 1e-5 (the interpolant is C1 and piecewise cubic: truncation ~1e-10,
    rounding ~1e-16/1e-5 x |ln L| ~ 1e-9 relative), so rtol 1e-6. Taken between the ln r
    nodes (H0 1.3% and Om 0.01 off the fiducial): on a node, where the second derivative
    jumps, a central difference is off by ~step x the jump."""
    z = np.geomspace(0.02, 2.5, 40)
    ev = sel.events(z)

    @jax.jit
    def f(x):
        return sel.log_likelihood(with_values(COSMO, ("H0", "Om"), x), ev)

    x0 = np.array([COSMO.H0 * 1.013, COSMO.Om + 0.01])
    grad = np.asarray(jax.grad(f)(jnp.asarray(x0)))
    np.testing.assert_allclose(grad, central_differences(f, x0, 1e-5), rtol=1e-6)


def test_score_has_zero_mean_over_grb_selected_events_and_their_fisher(sel, pool):
    """The score d ln p(z | det)/d(H0, Om) at the truth, averaged over the joint-rate
    sample's GRB-selected events (weighted; an independent draw of p(z | det)), is zero
    within its Monte Carlo error (3 sigma; measured -0.3 and -1.4 sigma): the selection
    term is unbiased. Its covariance is the expected Fisher matrix (within 15%: the
    sample's ~5,000 effective events and the table's kink at the luminosity function's
    cut, +-5% between grids; measured 0.95 and 0.94 of it). The normalisation alone,
    -N ln alpha (the form for selection on the data), has a mean score of ~100 sigma on
    the same events."""
    _, joint = pool
    ev = joint.events
    w = ev.weight / ev.weight.sum()
    n_eff = 1.0 / np.sum(w**2)
    data = sel.events(ev.z)
    names = ("H0", "Om")
    x0 = jnp.asarray([COSMO.H0, COSMO.Om])

    def per_event(x):
        cosmo = with_values(COSMO, names, x)
        return jax.vmap(lambda e: sel.log_likelihood(cosmo, e))(jax.tree.map(lambda a: a[:, None], data))

    score = np.asarray(jax.jit(jax.jacfwd(per_event))(x0))  # (n, 2)
    mean = w @ score
    cov = np.einsum("n,ni,nj->ij", w, score - mean, score - mean)
    error = np.sqrt(np.diag(cov) / n_eff)
    assert np.all(np.abs(mean) < 3.0 * error), (mean, error)
    fisher = np.asarray(sel.fisher(COSMO, names))
    np.testing.assert_allclose(np.diag(cov), np.diag(fisher), rtol=0.15)
    alpha_only = -np.asarray(jax.grad(lambda x: sel.log_alpha(with_values(COSMO, names, x)))(x0))[0]
    assert abs(alpha_only) > 10.0 * error[0]


def test_nuts_with_the_selection_term_matches_its_fisher_matrix(sel, pool):
    """NUTS on 2,000 GRB-selected redshifts whose distances carry no information (sigma
    1e12 Mpc): the posterior of H0 is the selection term's, its width that of
    `cosmology_fisher(..., selection=)` (~1.4%) within 15% (the 1,200 draws' own error
    on a width is ~4%, the Fisher matrix's from the table ~5%), and it contains the
    truth within 3 sigma; Om at its truth. (Measured: 1.04 against 0.93 km/s/Mpc.)"""
    _, joint = pool
    ev = joint.events
    p = ev.weight / ev.weight.sum()
    pick = np.asarray(jax.random.choice(jax.random.key(5), p.shape[0], (2000,), p=jnp.asarray(p)))
    z = ev.z[pick]
    dl = np.asarray(luminosity_distance(COSMO, z))
    sigma = np.full(z.shape, 1e12)
    post = sample_posterior(
        jax.random.key(0), COSMO, z, dl, sigma, ("H0",), selection=sel, n_chains=2, n_warmup=300,
        n_samples=600, bounds={"H0": (30.0, 150.0)},
    )  # fmt: skip
    assert post.converged
    fisher = np.asarray(cosmology_fisher(COSMO, z, sigma, ("H0",), selection=sel))
    expected = 1.0 / np.sqrt(fisher[0, 0])
    assert post.std[0] == pytest.approx(expected, rel=0.15), (post.std, expected)
    assert abs(post.mean[0] - COSMO.H0) < 3.0 * post.std[0]


def _catalog(joint, key, n):
    """n GRB-selected events, resampled from the joint events in proportion to their weight."""
    ev = joint.events
    p = ev.weight / ev.weight.sum()
    pick = np.asarray(jax.random.choice(key, p.shape[0], (n,), p=jnp.asarray(p)))
    return ev.z[pick], np.asarray(ev.params.dl)[pick], np.asarray(ev.params.v)[pick], ev.fisher[pick]


N_NODES = 96


def _posterior_mean(log_l, grid):
    """Posterior mean of H0/H0_true from a log-likelihood on `grid` (flat prior)."""
    post = np.exp(log_l - log_l.max())
    return float(np.trapezoid(post * grid, grid) / np.trapezoid(post, grid))


def _distance_log_likelihood(log_prior, z, dl, d_hat, v_hat, fim, grid):
    """ln L(H0/H0_true) on `grid` (Om at its truth, the bias in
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
    return total


def _pooled(joint):
    """ln p(iota) of the pooled prior, normalised, as a function of (iota, z) ignoring z."""
    norm = np.trapezoid(np.exp(np.asarray(joint.prior.log_density)), np.asarray(joint.prior.iota))

    def log_density(iota, _z):
        return np.asarray(joint.prior.log_density_iota(iota, None)) - np.log(norm)

    return log_density


def _selection_on_grid(sel, z, dl, grid):
    """sum_n ln p(z_n | det, H0) on the grid of H0/H0_true (Om at its truth; d_L exact)."""
    return np.asarray(_selection_at(sel, sel.events(z), jnp.asarray(dl), jnp.asarray(grid)))


@jax.jit
def _selection_at(sel, ev, dl, grid):
    def at(g):
        return sel.log_likelihood(with_values(COSMO, ("H0",), (COSMO.H0 * g)[None]), ev, dl / g)

    return jax.vmap(at)(grid)


def _alpha_only_on_grid(sel, n, grid):
    """-n ln alpha(H0) on the grid: the normalisation without its numerator P_det(z_n)."""
    log_alpha = jax.vmap(lambda g: sel.log_alpha(with_values(COSMO, ("H0",), (COSMO.H0 * g)[None])))
    return -n * np.asarray(log_alpha(jnp.asarray(grid)))


def test_noise_free_catalog_recovers_h0_only_with_the_conditioned_prior(sel, pool):
    """8,192 GRB-selected events without noise in their (d_L, v) estimates, the likelihood
    with the selection term ln p(z_n | det, H0): with the redshift-conditioned prior
    |dH0/H0| <= 0.1% (the issue's bound); with the pooled prior, too face-on for the
    nearby events, the miss is larger on the same events, so the check can fail.
    (Measured: -0.007% against -0.19%.)"""
    _, joint = pool
    z, dl, v, fim = _catalog(joint, jax.random.key(3), 8192)
    grid = np.linspace(0.99, 1.01, 201)  # 0.01% apart: a quarter of the catalog's width
    selection = _selection_on_grid(sel, z, dl, grid)
    shifts = {
        name: _posterior_mean(_distance_log_likelihood(lp, z, dl, dl, v, fim, grid) + selection, grid) - 1.0
        for name, lp in (("conditioned", joint.prior_by_z.log_density_at), ("pooled", _pooled(joint)))
    }
    assert abs(shifts["conditioned"]) <= 1e-3, shifts
    assert abs(shifts["pooled"]) > 1e-3, shifts


def test_noisy_catalogs_recover_h0_within_their_monte_carlo_error(sel, pool):
    """100 catalogs of 200 noisy events: each event's (d_L, v) estimate drawn about the truth
    from its Fisher block and its lensing scatter. The mean posterior H0 over the catalogs
    lies within 2 sigma of the truth, sigma being the Monte Carlo error of that mean, with
    the whole likelihood: the conditioned prior and the selection term. On the same
    catalogs two wrong likelihoods lie beyond 2 sigma: the pooled prior, and the
    selection normalisation alpha without its numerator P_det(z_n) (the form for a
    sample selected on the data). (Measured: +0.007 +- 0.012%, -0.173 +- 0.014% and
    -0.057 +- 0.012%.)"""
    _, joint = pool
    rng = np.random.default_rng(7)
    grid = np.linspace(0.97, 1.03, 121)  # 0.05% apart: a fifth of one catalog's width
    alpha_only = _alpha_only_on_grid(sel, 200, grid)
    means = {"whole": [], "pooled": [], "alpha only": []}
    for c in range(100):
        z, dl, v, fim = _catalog(joint, jax.random.key(100 + c), 200)
        cov = np.linalg.inv(fim)
        cov[:, 0, 0] += np.asarray(lensing_error(z, dl)) ** 2
        noise = np.einsum("nij,nj->ni", np.linalg.cholesky(cov), rng.standard_normal((len(z), 2)))
        d_hat, v_hat = dl + noise[:, 0], v + noise[:, 1]
        selection = _selection_on_grid(sel, z, dl, grid)
        data = z, dl, d_hat, v_hat, fim, grid
        conditioned = _distance_log_likelihood(joint.prior_by_z.log_density_at, *data)
        pooled = _distance_log_likelihood(_pooled(joint), *data)
        for name, log_l in (("whole", conditioned + selection), ("pooled", pooled + selection),
                            ("alpha only", conditioned + alpha_only)):  # fmt: skip
            means[name].append(_posterior_mean(log_l, grid))
    found = {}
    for name, m in means.items():
        shifts = np.asarray(m) - 1.0
        found[name] = (shifts.mean(), shifts.std(ddof=1) / np.sqrt(len(shifts)))
    inside = {name: bool(abs(mean) <= 2.0 * err) for name, (mean, err) in found.items()}
    assert inside == {"whole": True, "pooled": False, "alpha only": False}, found


def test_bad_input_names_the_parameter(sel):
    with pytest.raises(ValueError, match="z: events' redshifts"):
        sel.events([0.0005])
    with pytest.raises(ValueError, match="n_z must be"):
        _build(COSMO, n_z=4)
    with pytest.raises(ValueError, match="tau"):
        _build(COSMO, tau=0.0)
