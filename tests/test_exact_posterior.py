"""The exact (d_L, v) posterior (`exact_distance_error`).

Independent references: the strain itself (the amplitude form of the likelihood against
direct inner products of whitened strains), brute-force 2-D numpy integration of the
posterior on a dense uniform grid, the Gaussian limit at high SNR away from face-on, and
central finite differences.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxsiren as js
from jaxsiren.gw.fisher import polarisation_fisher
from jaxsiren.gw.network import polarisation_snr2, whitened_strain
from jaxsiren.sirens.distance_errors import FISHER_TOLERANCE
from jaxsiren.sirens.exact_posterior import DistancePrior, amplitude_gram, exact_distance_error

ALL_PARAMETERS = js.PARAMETER_NAMES
NUISANCE = ("mc", "eta", "theta", "phi", "psi", "tc", "phic")

D0 = 1500.0


@pytest.fixture(scope="module")
def source():
    net = js.network("ET", n_freq=61)
    ev = js.SourceParams(mc=1.4, eta=0.2496, dl=D0, theta=1.0, phi=2.0, psi=0.3, v=0.9, tc=0.0)
    plus, cross = (float(x) for x in polarisation_snr2(ev, net))
    return net, ev, plus, cross


def test_likelihood_is_the_amplitude_form(source):
    # ||h(d, v) - h(d0, v0)||^2 from the whitened strains of the network, against
    # P (a - a0)^2 + X (b - b0)^2 with a = (1+v^2) d0/d, b = 2 v d0/d: equal to rounding
    # (1e-10 relative: the strains' sums over 3 x 61 nodes).
    net, ev, plus, cross = source
    h0 = whitened_strain(ev, net)
    for d, v in ((1400.0, 0.95), (2100.0, 0.4), (900.0, 1.0), (1500.0, 0.0)):
        h = whitened_strain(eqx.tree_at(lambda e: (e.dl, e.v), ev, (d, v)), net)
        direct = float(jnp.sum(jnp.abs(h - h0) ** 2))
        a, b, a0, b0 = (1 + v**2) * D0 / d, 2 * v * D0 / d, 1 + ev.v**2, 2 * ev.v
        assert direct == pytest.approx(plus * (a - a0) ** 2 + cross * (b - b0) ** 2, rel=1e-10)


def _brute(plus, cross, v0, density_iota, log_prior_d, d_max, n=1200):
    """(mean, sd) of d_L on a uniform (iota, d) grid of n x 8n cells (numpy)."""
    iota = np.linspace(0.0, np.pi / 2, n)
    d = np.linspace(d_max / (8 * n), d_max, 8 * n)
    ii, dd = np.meshgrid(iota, d, indexing="ij")
    vv, u = np.cos(ii), D0 / dd
    ll = -0.5 * (plus * ((1 + vv**2) * u - (1 + v0**2)) ** 2 + cross * (2 * vv * u - 2 * v0) ** 2)
    ll = ll + np.log(np.maximum(density_iota(ii), 1e-300)) + log_prior_d(dd)
    p = np.exp(ll - ll.max())
    p /= p.sum()
    mean = (p * dd).sum()
    return mean, np.sqrt((p * (dd - mean) ** 2).sum())


CASES = [  # (SNR scale, v0, prior, d prior)
    (1.0, 0.3, "flat", "flat"),  # rho ~ 15: the banana, flat v prior
    (1.0, 0.9, "flat", "euclidean"),
    (1.0, 0.99, "face_on", "flat"),  # near face-on with the paper's GRB prior
    (0.2, 0.6, "flat", "euclidean"),  # rho ~ 8
    (10.0, 0.5, "jet", "flat"),  # rho ~ 60
]


@pytest.mark.parametrize("scale, v0, vprior, dprior", CASES)
def test_exact_against_brute_force(source, scale, v0, vprior, dprior):
    _, _, plus, cross = source
    p, x = plus * scale, cross * scale
    d_max = 4.0 * D0
    priors = {  # densities in iota (isotropy's sin(iota) for priors flat in v)
        "flat": (js.FlatPrior(), np.sin),
        "face_on": (js.FaceOnPrior(0.05), lambda i: np.exp(-0.5 * ((1 - np.cos(i)) / 0.05) ** 2) * np.sin(i)),
        "jet": (js.JetPrior(0.2), lambda i: np.exp(-0.5 * (i / 0.2) ** 2)),
    }
    prior, density_iota = priors[vprior]
    dp = DistancePrior.flat(d_max) if dprior == "flat" else DistancePrior.euclidean(d_max)
    log_prior_d = (lambda d: 0.0 * d) if dprior == "flat" else (lambda d: 2 * np.log(d))
    err = exact_distance_error(p, x, D0, v0, prior, dp)
    mean, sd = _brute(p, x, v0, density_iota, log_prior_d, d_max)
    # The brute-force grid (1,200 x 9,600 cells) resolves the posterior to ~0.3% of its
    # width (measured by halving it); 1% of sd for both moments.
    assert float(err.sigma) == pytest.approx(sd, rel=1e-2)
    assert float(err.bias) == pytest.approx(mean - D0, abs=1e-2 * sd)


def test_gaussian_limit(source):
    # At high SNR away from face-on the posterior is Gaussian: the exact sd tends to the
    # Fisher one (flat priors), as 1/rho; at rho ~ 1,500 within 1% (the d_L nonlinearity is
    # ~sigma/d ~ 0.5%), and the noise-averaged width and RMS equal it too.
    _, _, plus, cross = source
    p, x = plus * 1e4, cross * 1e4
    for v0 in (0.2, 0.5):
        fim = polarisation_fisher(p, x, D0, v0)
        gauss = float(jnp.sqrt(jnp.linalg.inv(fim)[0, 0]))
        exact = exact_distance_error(p, x, D0, v0, js.FlatPrior())
        assert float(exact.sigma) == pytest.approx(gauss, rel=1e-2)
        noisy = exact_distance_error(p, x, D0, v0, js.FlatPrior(), noise=True)
        assert float(noisy.sigma) == pytest.approx(gauss, rel=2e-2)
        assert float(noisy.rms) == pytest.approx(gauss, rel=5e-2)


def test_fisher_fails_for_a_flat_prior_near_face_on(source):
    # The banana: the exact width of a rho ~ 15 face-on-ish event with a flat v prior is
    # not the truncated-Gaussian one (a factor 2-3, the measurement).
    _, _, plus, cross = source
    fim = polarisation_fisher(plus, cross, D0, 0.3)
    fisher = float(js.distance_error(fim, D0, 0.3, js.FlatPrior()).sigma)
    exact = float(exact_distance_error(plus, cross, D0, 0.3).sigma)
    assert exact > 1.5 * fisher


def test_gradient_against_finite_differences(source):
    # d sigma/d plus by autodiff against central differences (h = 1e-5 relative:
    # truncation ~1e-10, round-off ~1e-11 of the quadrature's smooth sum; 1e-6).
    _, _, plus, cross = source

    def sd(p):
        return exact_distance_error(p, cross, D0, 0.6, js.FaceOnPrior(0.2)).sigma

    h = 1e-5 * plus
    fd = (float(sd(plus + h)) - float(sd(plus - h))) / (2 * h)
    assert float(jax.grad(sd)(plus)) == pytest.approx(fd, rel=1e-6)


def test_no_signal_and_bad_input(source):
    _, _, plus, cross = source
    err = exact_distance_error(np.array([0.0, plus]), np.array([0.0, cross]), D0, 0.5)
    assert np.isinf(err.sigma[0]) and bool(err.singular[0]) and np.isfinite(err.sigma[1])
    with pytest.raises(ValueError, match="plus"):
        exact_distance_error(-1.0, cross, D0, 0.5)
    with pytest.raises(ValueError, match="dl"):
        exact_distance_error(plus, cross, -5.0, 0.5)
    with pytest.raises(ValueError, match="v must lie"):
        exact_distance_error(plus, cross, D0, 1.5)


def test_comoving_prior_is_the_volume_density(cosmo):
    # ln p(d_L) of the comoving prior against dV_C/dz/(1+z)/(d d_L/dz) in numpy at z = 0.5.
    prior = DistancePrior.comoving(cosmo)

    def reference(z, h=1e-5):  # (d_L, ln p) by central differences of d_L(z)
        dl_of = lambda x: float(js.luminosity_distance(cosmo, x))  # noqa: E731
        dl, ddl = dl_of(z), (dl_of(z + h) - dl_of(z - h)) / (2 * h)
        dc = dl / (1 + z)
        return dl, np.log(dc**2 * (ddl - dc) / (1 + z) / (1 + z) / ddl)

    (d1, ref1), (d2, ref2) = reference(0.5), reference(1.5)
    # Differences of ln p (the normalisation is free); the table is log-spaced in z with
    # 2,048 nodes: interpolation error ~1e-5.
    got = float(prior.log_prob(d2)) - float(prior.log_prob(d1))
    assert got == pytest.approx(ref2 - ref1, abs=1e-4)


def test_fisher_block_carries_the_amplitudes_gram(source):
    # The paper's (d_L, v) block from jacfwd is J^T diag(P, X) J: amplitude_gram inverts
    # it to polarisation_snr2's (P, 0, X). The two come from different programs over the
    # same 3 x 61 nodes; 1e-9 relative allows the (1 - v^2)^-2 = 28x loss of the inversion
    # at v = 0.9 on top of the sums' rounding.
    net, ev, plus, cross = source
    fim = js.fisher_matrix(ev, net, ("dl", "v"))
    p, c, x = (float(t) for t in amplitude_gram(fim, ev.dl, ev.v))
    assert p == pytest.approx(plus, rel=1e-9) and x == pytest.approx(cross, rel=1e-9)
    assert abs(c) < 1e-9 * np.sqrt(plus * cross)
    # So method "exact" from the block is exact_distance_error from (P, X).
    dp = DistancePrior.euclidean(4 * D0)
    a = js.distance_error(fim, ev.dl, ev.v, js.FlatPrior(), "exact", distance_prior=dp)
    b = exact_distance_error(plus, cross, ev.dl, ev.v, js.FlatPrior(), dp)
    assert float(a.sigma) == pytest.approx(float(b.sigma), rel=1e-7)


def test_correlated_amplitudes_against_brute_force():
    # A marginal block carries a cross term C between the amplitudes: the posterior with
    # G = [[P, C], [C, X]] against the dense numpy grid (1% as for the diagonal cases).
    plus, mixed, cross, v0 = 120.0, -60.0, 90.0, 0.7
    d_max = 4.0 * D0
    # The (d_L, v) block of that G: F = J^T G J.
    j = np.array([[-(1 + v0**2) / D0, 2 * v0], [-2 * v0 / D0, 2.0]])
    fim = j.T @ np.array([[plus, mixed], [mixed, cross]]) @ j
    err = js.distance_error(fim, D0, v0, js.FlatPrior(), "exact", distance_prior=DistancePrior.flat(d_max))
    iota = np.linspace(0.0, np.pi / 2, 1200)
    d = np.linspace(d_max / 9600, d_max, 9600)
    ii, dd = np.meshgrid(iota, d, indexing="ij")
    vv, u = np.cos(ii), D0 / dd
    ra, rb = (1 + vv**2) * u - (1 + v0**2), 2 * vv * u - 2 * v0
    ll = -0.5 * (plus * ra**2 + 2 * mixed * ra * rb + cross * rb**2) + np.log(np.maximum(np.sin(ii), 1e-300))
    p = np.exp(ll - ll.max())
    p /= p.sum()
    mean = (p * dd).sum()
    assert float(err.sigma) == pytest.approx(np.sqrt((p * (dd - mean) ** 2).sum()), rel=0.01)
    assert float(err.bias) == pytest.approx(mean - D0, abs=0.01 * np.sqrt((p * (dd - mean) ** 2).sum()))


def test_marginalising_nuisances_widens_the_exact_error(source):
    # A Schur complement only removes information: with the sky and phases free the exact
    # error can only grow, and with every width 0 it is the paper block's.
    net, ev, _, _ = source
    full = js.fisher_matrix(ev, net, ALL_PARAMETERS)
    known = js.marginal_fisher(full, ALL_PARAMETERS, ("dl", "v"), {p: 0.0 for p in NUISANCE}).fim
    free = js.marginal_fisher(full, ALL_PARAMETERS, ("dl", "v"), {"mc": 0.0, "eta": 0.0, "tc": 0.0}).fim
    dp = DistancePrior.euclidean(4 * D0)
    s_known, s_free = (
        float(js.distance_error(f, ev.dl, ev.v, js.FlatPrior(), "exact", distance_prior=dp).sigma)
        for f in (known, free)
    )
    paper = float(
        js.distance_error(
            js.fisher_matrix(ev, net, ("dl", "v")), ev.dl, ev.v, None, "exact", distance_prior=dp
        ).sigma
    )
    assert s_known == pytest.approx(paper, rel=1e-9) and s_free > s_known
    with pytest.raises(ValueError, match=r"\|v\|"):
        js.distance_error(known, ev.dl, 1.0, js.FlatPrior(), "exact")


def test_fisher_validity_marks_where_the_gaussian_fails(source):
    # rho ~ 15 near face-on with a flat v prior (the banana): the Fisher-based posterior
    # error is 0.4x the exact one (617 against 248 Mpc, the brute-force case above), far
    # beyond FISHER_TOLERANCE; the same source 10x louder (rho ~ 150) at v = 0.3 is inside it.
    net, ev, _, _ = source
    dp = DistancePrior.flat(4 * D0)
    face_on = np.asarray(js.fisher_matrix(eqx.tree_at(lambda e: e.v, ev, 0.95), net, ("dl", "v")))
    loud = 100.0 * np.asarray(js.fisher_matrix(eqx.tree_at(lambda e: e.v, ev, 0.3), net, ("dl", "v")))
    ratio, exact = js.fisher_validity(
        np.stack([face_on, loud]), D0, np.array([0.95, 0.3]), js.FlatPrior(), dp
    )
    assert abs(float(ratio[0]) - 1) > 2 * FISHER_TOLERANCE
    assert abs(float(ratio[1]) - 1) < FISHER_TOLERANCE / 2 and np.all(np.isfinite(exact))
    # No information: both errors infinite, ratio 1 (nothing claimed either way).
    r0, e0 = js.fisher_validity(np.zeros((2, 2)), D0, 0.5, js.FlatPrior(), dp)
    assert float(r0) == 1.0 and np.isinf(float(e0))


def test_gradient_through_the_fisher_block(source, central_differences):
    # d sigma / d(F_dd, F_dv, F_vv, v) of method "exact" by autodiff against central
    # differences. At v = 0.9 the block is nearly singular (det / (F_dd F_vv) = 2.7e-3), so
    # sigma is steep in its entries: central differences' truncation error, measured, is
    # 2.4e-6 relative at a 1e-5 step and 2.4e-8 at 1e-6 (falling as h^2). Step 1e-6:
    # truncation <= 1e-7, round-off ~1e-13 / 1e-6 = 1e-7; tolerance 1e-6. Off diagonal,
    # F_dv and F_vd move together, as a symmetric block does.
    net, ev, _, _ = source
    fim = np.asarray(js.fisher_matrix(ev, net, ("dl", "v")))

    def sd(x):
        f = jnp.array([[x[0], x[1]], [x[1], x[2]]])
        return js.distance_error(f, D0, x[3], js.FaceOnPrior(0.2), "exact").sigma

    x0 = np.array([fim[0, 0], fim[0, 1], fim[1, 1], 0.9])
    grad = np.asarray(jax.grad(sd)(jnp.asarray(x0)))
    fd = central_differences(lambda x: sd(jnp.asarray(x)), x0, 1e-6)
    np.testing.assert_allclose(grad, fd, rtol=1e-6, atol=1e-12)
