"""The forecast as a differentiable function of the design (issue 10, parts 2-3).

Independent references: the catalog pipeline (`simulate_catalog` + `fisher_summary`, the
hard cut through the public, non-traced entry points) and central finite differences.
"""

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxsiren as js
from jaxsiren.sirens.error_budget import distance_derivative
from jaxsiren.study import design as dz
from jaxsiren.study import pipeline

# A coarse frequency grid keeps compiles short; both sides of every comparison use it.
GRID = {"n_freq": 41}


@pytest.fixture(scope="module")
def setup_c():
    cfg = js.preset("C").replace(n_events=60)
    cat = js.simulate_catalog(
        jax.random.key(cfg.seed), network=js.assemble.network_of(cfg, **GRID),
        population=js.assemble.population_of(cfg), prior=js.FaceOnPrior(cfg.sigma_v),
        cosmo=js.assemble.cosmology_of(cfg), snr_threshold=cfg.threshold, n_events=cfg.n_events,
        batch_size=256,
    )  # fmt: skip
    sample = js.population_sample(cfg, jax.random.key(cfg.seed), cat.n_drawn)
    return cfg, cat, sample, js.Design.from_config(cfg, **GRID)


def test_hard_cut_limit_is_the_catalog(setup_c):
    cfg, cat, sample, design = setup_c
    # Same key, same stream: with as many sources as the catalog drew, the tau -> 0
    # forecast selects exactly the catalog's events, so both Fisher matrices agree to
    # round-off (1e-9 allows for the catalog's fixed-order sums vs the weighted ones).
    f = js.forecast(design, sample, tau=1e-7)
    ref = pipeline.fisher_summary(cat, cfg)
    assert float(f.detected_fraction) * cat.n_drawn == pytest.approx(len(cat), abs=1e-6)
    assert float(f.sigma_H0_over_H0) == pytest.approx(ref["sigma_H0_over_H0"], rel=1e-9)
    assert float(f.sigma_Om) == pytest.approx(ref["sigma_Om"], rel=1e-9)
    np.testing.assert_allclose(float(f.mean_sigma_dl_over_dl), np.mean(cat.sigma_inst / cat.dl), rtol=1e-9)


def test_default_tau_stays_near_the_hard_cut(setup_c):
    _, _, sample, design = setup_c
    soft, hard = js.forecast(design, sample), js.forecast(design, sample, tau=1e-7)
    # tau = 1 smears the cut over +-1 in SNR; the sources there carry little information,
    # so sigma(H0) moves by far less than the ~10% seed scatter of a 60-event catalog.
    assert float(soft.sigma_H0_over_H0) == pytest.approx(float(hard.sigma_H0_over_H0), rel=0.05)
    assert float(soft.detected_fraction) == pytest.approx(float(hard.detected_fraction), abs=0.05)


def _leaves(design):
    """(label, getter) of every knob the user can differentiate."""
    out = [("sigma_v", lambda d: d.sigma_v), ("snr_threshold", lambda d: d.snr_threshold),
           ("n_events", lambda d: d.n_events), ("f_low", lambda d: d.network.f_low)]  # fmt: skip
    for k in range(design.network.n_det):
        for field in ("latitude", "longitude", "gamma", "zeta", "noise_scale"):
            out.append((f"{field}[{k}]", lambda d, k=k, f=field: getattr(d.network.detectors[k], f)))
    return out


@pytest.mark.parametrize("name", ["ET", "ET+CE"])
def test_gradient_against_central_differences(name, cosmo):
    cfg = js.preset("A" if name == "ET+CE" else "C").replace(n_events=500)
    design = js.Design.from_config(cfg, **GRID)
    # f_low at 2 Hz, inside the grid laid from 1 Hz (at the grid's start it is one-sided).
    design = eqx.tree_at(lambda d: d.network.f_low, design, 2.0)
    sample = js.population_sample(cfg, jax.random.key(3), 128)
    fn = lambda d: js.forecast(d, sample).sigma_H0_over_H0  # noqa: E731
    if name == "ET":  # the one-program gradient ...
        fc, grad = js.forecast_gradient(design, sample)
        assert float(fc.sigma_H0_over_H0) == pytest.approx(float(fn(design)), rel=1e-12)
    else:  # ... and a caller's own jax.grad of the forecast, both against differences
        # (jitted: one program; an eager grad compiles its forward and backward passes apart)
        grad = jax.jit(jax.grad(fn))(design)
    assert isinstance(grad, js.Design)
    scale = max(abs(float(g(grad)) * float(g(design))) for _, g in _leaves(design))
    for label, get in _leaves(design):
        x = float(get(design))
        # Central differences with h = 1e-5 (relative for the scales): truncation
        # h^2 f''' / 6 ~ 1e-10 f, round-off eps f / h ~ 1e-11 f for sigma ~ 1e-2.
        # Agreement to 1e-5 of the largest (gradient x value) over all knobs, or 1e-4
        # relative, whichever is looser, covers both with margin.
        h = 1e-5 * max(abs(x), 1.0)
        up = fn(eqx.tree_at(get, design, x + h))
        down = fn(eqx.tree_at(get, design, x - h))
        fd = float(up - down) / (2 * h)
        ad = float(get(grad))
        assert np.isfinite(ad), label
        assert ad == pytest.approx(fd, rel=1e-4, abs=1e-5 * scale / max(abs(x), 1.0)), label
    # Every detector's geometry matters for ET+CE (nonzero gradients).
    assert all(float(g(grad)) != 0.0 for lab, g in _leaves(design) if lab.startswith("gamma"))


def test_gradient_of_another_field(count_compiles):
    # forecast_gradient(of=...) differentiates any scalar field: d sigma(Om) against central
    # differences on the ET gradient test's design and sample (same step and tolerance
    # argument as there; sigma(Om) ~ 0.1, so round-off eps f / h ~ 1e-12).
    cfg = js.preset("C").replace(n_events=500)
    design = eqx.tree_at(lambda d: d.network.f_low, js.Design.from_config(cfg, **GRID), 2.0)
    sample = js.population_sample(cfg, jax.random.key(3), 128)
    _, grad_h0 = js.forecast_gradient(design, sample)  # compiled by the ET test, if it ran
    with count_compiles() as n:  # the field is an input of the program, not part of it
        fc, grad = js.forecast_gradient(design, sample, of="sigma_Om")
    assert n[0] == 0
    assert float(grad.sigma_v) != float(grad_h0.sigma_v)
    fn = lambda d: js.forecast(d, sample).sigma_Om  # noqa: E731
    assert float(fc.sigma_Om) == pytest.approx(float(fn(design)), rel=1e-12)
    for get in (lambda d: d.sigma_v, lambda d: d.snr_threshold, lambda d: d.network.detectors[0].gamma):
        x = float(get(design))
        h = 1e-5 * max(abs(x), 1.0)
        fd = float(fn(eqx.tree_at(get, design, x + h)) - fn(eqx.tree_at(get, design, x - h))) / (2 * h)
        assert float(get(grad)) == pytest.approx(fd, rel=1e-4), float(get(grad))
        assert float(get(grad)) != 0.0


def test_no_nan_at_the_edges(setup_c):
    cfg, _, _, design = setup_c
    # 128 sources, as in the ET gradient test: the compiled gradient is shared.
    sample = js.population_sample(cfg, jax.random.key(3), 128)
    n = sample.z.shape[0]
    # v = 1 exactly (xi = 0), a source far above threshold (z = 0.01) and one with zero
    # weight (z = 9.5, rho << rho_th).
    z = sample.z.at[0].set(0.01).at[1].set(9.5)
    dl = js.luminosity_distance(sample.cosmo, z)
    edited = eqx.tree_at(
        lambda s: (s.xi, s.z, s.params.dl, s.ddl_dz, s.hubble),
        sample,
        (
            sample.xi.at[0].set(0.0).at[2].set(0.0),
            z,
            dl,
            distance_derivative(sample.cosmo, z),
            js.hubble_parameter(sample.cosmo, z),
        ),
    )
    terms = dz.forecast_terms(design, edited)
    assert float(terms.snr[0, 0]) > 100 and float(terms.weight[0, 1]) < 1e-9
    fc, grad = js.forecast_gradient(design, edited)
    assert np.isfinite(float(fc.sigma_H0_over_H0))
    for leaf in jax.tree.leaves(grad):
        assert np.all(np.isfinite(np.asarray(leaf)))
    assert n == edited.z.shape[0]


def test_design_validation():
    cfg = js.preset("C")
    design = js.Design.from_config(cfg, **GRID)
    with pytest.raises(ValueError, match="sigma_v"):
        eqx.tree_at(lambda d: d.sigma_v, design, -0.1).__check_init__()
    with pytest.raises(ValueError, match="prior must be one of"):
        js.Design(design.network, 0.05, 0.1, 8.0, 1000.0, prior="flat")
    with pytest.raises(ValueError, match="n_sources"):
        js.population_sample(cfg, jax.random.key(0), 0)
    with pytest.raises(ValueError, match="of must be one of"):
        js.forecast_gradient(design, None, of="fisher")  # a matrix: no gradient of a scalar
    assert jnp.asarray(design.sigma_v).dtype == jnp.float64 or isinstance(design.sigma_v, float)


def test_counterpart_design_gradients_reach_the_jet(cosmo):
    """With a jet and an instrument the forecast weights each (isotropic) source by its GRB's
    detection probability too; d sigma(H0)/d(jet core angle, core luminosity) agrees with
    central differences (same step and tolerance argument as above), and the GW-only and
    GRB factors multiply (the detected fraction is the mean of their product)."""
    from jaxsiren.sirens import counterpart

    cfg = js.preset("C").replace(n_events=500)
    jet = counterpart.Jet("gaussian", 0.3, 3e51)  # wide and bright: many of 128 sources count
    prior = js.TabulatedPrior.from_density(
        np.linspace(0, np.pi / 2, 257), np.exp(-0.5 * (np.linspace(0, np.pi / 2, 257) / 0.3) ** 2)
    )
    base = js.Design.from_config(cfg, **GRID)
    design = dz.Design(
        base.network, base.sigma_v, base.sigma_iota, base.snr_threshold, base.n_events, "implied",
        (jet, counterpart.instrument("THESEUS-XGIS")), prior,
    )  # fmt: skip
    sample = js.population_sample(cfg, jax.random.key(3), 128)
    terms = dz.forecast_terms(design, sample)
    v = dz.inclination_of(design, sample.xi)
    p_grb = counterpart.detection_probability(*design.counterpart, sample.z, sample.params.dl, v)
    gw = jax.scipy.special.ndtr(terms.snr[0] - design.snr_threshold)
    np.testing.assert_allclose(np.asarray(terms.weight[0]), np.asarray(gw * p_grb), rtol=1e-12)
    fn = lambda d: js.forecast(d, sample).sigma_H0_over_H0  # noqa: E731
    _, grad = js.forecast_gradient(design, sample)
    for get in (lambda d: d.counterpart[0].theta_c, lambda d: d.counterpart[0].l_core):
        x = float(get(design))
        h = 1e-5 * abs(x)
        fd = float(fn(eqx.tree_at(get, design, x + h)) - fn(eqx.tree_at(get, design, x - h))) / (2 * h)
        assert float(get(grad)) == pytest.approx(fd, rel=1e-4)
        assert float(get(grad)) != 0.0


def test_exact_method_forecast_is_the_exact_catalog(setup_c):
    # method = "exact" through the forecast: at the hard cut it selects the catalog's events
    # and gives each the error a catalog simulated with method "exact" gives (the same d_L
    # prior, comoving in the fiducial cosmology): sigma(H0) to 1e-9, as the paper's method.
    cfg, _, sample, design = setup_c
    cfg = cfg.replace(method="exact")
    cat = js.simulate_catalog(
        jax.random.key(cfg.seed), network=js.assemble.network_of(cfg, **GRID),
        population=js.assemble.population_of(cfg), prior=js.FaceOnPrior(cfg.sigma_v),
        cosmo=js.assemble.cosmology_of(cfg), snr_threshold=cfg.threshold, n_events=cfg.n_events,
        batch_size=256, method="exact",
    )  # fmt: skip
    exact = dataclasses.replace(design, method="exact")
    f = js.forecast(exact, sample, tau=1e-7)
    ref = pipeline.fisher_summary(cat, cfg)
    assert float(f.sigma_H0_over_H0) == pytest.approx(ref["sigma_H0_over_H0"], rel=1e-9)
    # d sigma(H0)/d sigma_v through the exact posterior against central differences
    # (h = 1e-5 relative: truncation ~1e-10, round-off ~1e-11 of sigma; 1e-5 relative).
    fn = lambda d: js.forecast(d, sample).sigma_H0_over_H0  # noqa: E731
    grad = jax.jit(jax.grad(fn))(exact)
    x = float(exact.sigma_v)
    h = 1e-5 * x
    fd = (
        float(fn(eqx.tree_at(lambda d: d.sigma_v, exact, x + h)))
        - float(fn(eqx.tree_at(lambda d: d.sigma_v, exact, x - h)))
    ) / (2 * h)
    assert float(grad.sigma_v) == pytest.approx(fd, rel=1e-5)
    with pytest.raises(ValueError, match="method must be one of"):
        dataclasses.replace(design, method="laplace")
