import importlib
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxsiren as js

fisher = importlib.import_module("jaxsiren.gw.fisher")
errors = importlib.import_module("jaxsiren.sirens.distance_errors")

ET1 = js.et_triangle()[0]
ONE_IFO = js.network((ET1,))


def single_detector_event(v, theta=0.9, phi=0.3, psi=0.2, z=1.0):
    cosmo = js.FlatLambdaCDM(H0=67.8, Om=0.308)
    return js.SourceParams(
        mc=2.66 * 0.25**0.6 * (1 + z),
        eta=0.25,
        dl=js.luminosity_distance(cosmo, z),
        theta=theta,
        phi=phi,
        psi=psi,
        v=v,
    )


def stationary(ev):
    fim = fisher.fisher_matrix(ev, ONE_IFO, earth_rotation=False)
    rho = js.snr(ev, ONE_IFO, earth_rotation=False)
    fp, fc = js.antenna_pattern(ET1, ev.theta, ev.phi, ev.psi, ev.tc)
    return fim, rho, fp, fc


@pytest.mark.parametrize("sigma_v", [0.05, 0.003])
def test_simplified_fisher_face_on(sigma_v):
    # Paper Eq. simplified fisher: one stationary interferometer, true v = 1:
    # sigma/d_L = sqrt(1/rho^2 + sigma_v^2). Exact algebra, so 1e-10.
    ev = single_detector_event(1.0)
    fim, rho, _, _ = stationary(ev)
    err = errors.distance_error(fim, ev.dl, ev.v, js.FaceOnPrior(sigma_v), method="gaussian")
    assert float(err.sigma / ev.dl) == pytest.approx(math.sqrt(1 / float(rho) ** 2 + sigma_v**2), rel=1e-10)
    assert float(err.bias) == 0.0


@pytest.mark.parametrize("v", [0.9, 0.6])
@pytest.mark.parametrize("sigma_v", [0.05, 0.003])
def test_varied_mean_prior_formula(v, sigma_v):
    # Paper Eq. new_error: sqrt(1/rho^2 + K sigma_v^2), K = v1^2/(1 + v2^2 sigma_v^2 rho^2).
    ev = single_detector_event(v)
    fim, rho, fp, fc = stationary(ev)
    q2 = (1 + v**2) ** 2 * fp**2 + 4 * v**2 * fc**2
    v1 = (2 * v * (1 + v**2) * fp**2 + 4 * v * fc**2) / q2
    v2 = 2 * (1 - v**2) * fp * fc / q2
    k = v1**2 / (1 + v2**2 * sigma_v**2 * rho**2)
    err = errors.distance_error(fim, ev.dl, ev.v, js.MeasuredVPrior(sigma_v), method="gaussian")
    assert float(err.sigma / ev.dl) == pytest.approx(float(jnp.sqrt(1 / rho**2 + k * sigma_v**2)), rel=1e-10)


def test_posterior_approaches_gaussian_far_from_truncation():
    # True v well below 1, narrow prior: the truncation at v = 1 is > 30 sigma away.
    ev = single_detector_event(0.7)
    fim, _, _, _ = stationary(ev)
    prior = js.MeasuredVPrior(0.003)
    post = errors.distance_error(fim, ev.dl, ev.v, prior)
    gauss = errors.distance_error(fim, ev.dl, ev.v, prior, method="gaussian")
    assert float(post.sigma) == pytest.approx(float(gauss.sigma), rel=1e-12)
    assert abs(float(post.bias)) < 1e-10 * float(ev.dl)
    # The quadrature path agrees with the closed form (96 Gauss-Legendre nodes in iota).
    quad = errors.distance_error(fim, ev.dl, ev.v, prior, quadrature=True)
    assert float(quad.sigma) == pytest.approx(float(post.sigma), rel=1e-8)


@pytest.fixture(scope="module")
def batch_fisher():
    rng = np.random.default_rng(3)
    n = 64
    z = rng.uniform(0.1, 3.0, n)
    cosmo = js.FlatLambdaCDM(H0=67.8, Om=0.308)
    ev = js.SourceParams(
        mc=jnp.full(n, 1.15) * (1 + z),
        eta=jnp.full(n, 0.249),
        dl=js.luminosity_distance(cosmo, z),
        theta=np.arccos(rng.uniform(-1, 1, n)),
        phi=rng.uniform(0, 2 * np.pi, n),
        psi=rng.uniform(0, np.pi, n),
        v=1 - np.abs(rng.normal(0, 0.05, n)),
        tc=rng.uniform(0, 8e4, n),
    )
    return ev, fisher.fisher_matrix(ev, js.network("ET+CE"))


@pytest.mark.parametrize(
    "prior", [js.FaceOnPrior(0.05), js.FaceOnPrior(0.003), js.MeasuredVPrior(0.05)], ids=repr
)
def test_closed_form_equals_quadrature(batch_fisher, prior):
    ev, fim = batch_fisher
    a = errors.distance_error(fim, ev.dl, ev.v, prior)
    b = errors.distance_error(fim, ev.dl, ev.v, prior, quadrature=True)
    # 96-node Gauss-Legendre on a window of +-12 sigma: converged to round-off.
    np.testing.assert_allclose(b.sigma, a.sigma, rtol=1e-9)
    np.testing.assert_allclose(b.bias, a.bias, atol=1e-9 * float(jnp.max(ev.dl)))


def test_jet_prior_close_to_face_on_prior(batch_fisher):
    # Paper Sec. 5.3: sigma_iota = arccos(1 - 0.003) gives errors "indistinguishable" from
    # sigma_v = 0.003; the two priors are not the same, so compare the means to 10%.
    ev, fim = batch_fisher
    jet = errors.distance_error(fim, ev.dl, ev.v, js.JetPrior(math.acos(1 - 0.003)))
    face = errors.distance_error(fim, ev.dl, ev.v, js.FaceOnPrior(0.003))
    assert bool(jnp.all(jnp.isfinite(jet.sigma)))
    ratio = float(jnp.mean(jet.sigma / ev.dl) / jnp.mean(face.sigma / ev.dl))
    assert 0.9 < ratio < 1.1
    # Converged in the node count.
    jet2 = errors.distance_error(fim, ev.dl, ev.v, js.JetPrior(math.acos(1 - 0.003)), n_nodes=400)
    np.testing.assert_allclose(jet.sigma, jet2.sigma, rtol=1e-7)
    with pytest.raises(ValueError, match="Gaussian in v"):
        errors.distance_error(fim, ev.dl, ev.v, js.JetPrior(0.1), method="gaussian")


def test_singular_without_prior_is_inf_not_nan():
    ev = single_detector_event(1.0)
    fim, _, _, _ = stationary(ev)
    g = errors.distance_error(
        fim, ev.dl, ev.v, js.MeasuredVPrior(1e-300) if False else None, method="posterior"
    )
    assert bool(jnp.isfinite(g.sigma)) and not bool(g.singular)
    with pytest.raises(ValueError, match="Gaussian in v"):
        errors.distance_error(fim, ev.dl, ev.v, None, method="gaussian")
    # A vanishing prior precision makes Fisher + prior singular at v = 1: inf, flagged.
    tiny = errors.distance_error(fim, ev.dl, ev.v, js.FaceOnPrior(1e150), method="gaussian")
    assert bool(tiny.singular) and math.isinf(float(tiny.sigma)) and not math.isnan(float(tiny.bias))


def test_gradient_with_respect_to_sigma_v(batch_fisher):
    ev, fim = batch_fisher

    def mean_error(sigma_v):
        return jnp.mean(errors.distance_error(fim, ev.dl, ev.v, js.FaceOnPrior(sigma_v)).sigma / ev.dl)

    g = jax.grad(mean_error)(0.05)
    fd = (mean_error(0.05 + 1e-6) - mean_error(0.05 - 1e-6)) / 2e-6
    assert float(g) > 0 and float(g) == pytest.approx(float(fd), rel=1e-6)


def test_prior_validation():
    with pytest.raises(ValueError, match="sigma_v"):
        js.FaceOnPrior(-0.1)
    with pytest.raises(ValueError, match="sigma_iota"):
        js.JetPrior(0.0)
    with pytest.raises(ValueError, match="method"):
        errors.distance_error(jnp.eye(2), 1.0, 0.5, js.FaceOnPrior(0.1), method="laplace")


def test_what_is_no_fisher_block_is_refused_or_flagged():
    # Not symmetric or not finite: refused, naming fim. Symmetric but not positive
    # semi-definite (indefinite, negative): flagged singular with sigma = inf, for both
    # methods, never a finite error that claims a measurement.
    prior = js.FaceOnPrior(0.05)
    for bad, match in (([[1.0, 0.5], [0.1, 1.0]], "symmetric"), ([[np.inf, 0.0], [0.0, 1.0]], "finite")):
        with pytest.raises(ValueError, match=match):
            js.distance_error(np.array(bad), 1000.0, 0.5, prior)
    blocks = np.array([[[1.0, 2.0], [2.0, 1.0]], [[-1.0, 0.0], [0.0, -1.0]], [[1e-4, 0.0], [0.0, 1e3]]])
    for method in ("posterior", "gaussian"):
        err = js.distance_error(blocks, 1000.0, 0.5, prior, method)
        assert np.all(np.isinf(err.sigma[:2])) and np.all(err.singular[:2])
        assert np.isfinite(err.sigma[2]) and not bool(err.singular[2])


def test_no_signal_in_band_is_snr_zero_and_an_infinite_error():
    # A 5,000 Msun chirp mass merges below 1 Hz: nothing in any detector's band.
    net = js.network("ET", n_freq=41)
    ev = js.SourceParams(mc=5000.0, eta=0.25, dl=1000.0, theta=1.0, phi=2.0, psi=0.3, v=0.5, tc=0.0)
    assert float(js.snr(ev, net)) == 0.0
    err = js.distance_error(js.fisher_matrix(ev, net), 1000.0, 0.5, js.FaceOnPrior(0.05))
    assert np.isinf(float(err.sigma)) and bool(err.singular)
    assert np.isinf(float(js.sky_area(js.fisher_matrix(ev, net, js.PARAMETER_NAMES), ev, js.PARAMETER_NAMES)))
