"""Detector duty cycles: the states, the catalog's draws, and the forecast's expectation.

Independent references: the binomial distribution of the draws, the detectors' own SNRs
and Fisher matrices summed by hand, central finite differences of the smooth
expectation, and catalogs against the forecast within their seed scatter.
"""

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxsiren as js
from jaxsiren.gw import duty_cycle as dc
from jaxsiren.study import design as dz
from jaxsiren.study import pipeline

GRID = {"n_freq": 41}


def test_states_and_their_probabilities():
    net = js.network("ET")
    net = eqx.tree_at(lambda n: n.detectors, net, tuple(
        dataclasses.replace(d, duty_cycle=p) for d, p in zip(net.detectors, (0.9, None, 0.6), strict=True)
    ))  # fmt: skip
    assert dc.cycled(net) == (0, 2)
    masks, prob = dc.on_states(net), np.asarray(dc.state_probabilities(net))
    # Detector 1 has no duty cycle: on in every state; the other two give 2^2 states.
    assert masks.shape == (4, 3) and np.all(masks[:, 1] == 1)
    expect = {(1, 1): 0.9 * 0.6, (1, 0): 0.9 * 0.4, (0, 1): 0.1 * 0.6, (0, 0): 0.1 * 0.4}
    for m, p in zip(masks, prob, strict=True):
        assert p == pytest.approx(expect[(m[0], m[2])], rel=1e-15)
    assert prob.sum() == pytest.approx(1.0, rel=1e-15)
    paper = js.network("ET")
    assert dc.cycled(paper) == () and dc.on_states(paper).tolist() == [[1.0, 1.0, 1.0]]


def test_draws_are_binomial_and_independent_of_the_batch():
    net = dc.with_duty_cycle(js.network("ET+CE"), 0.85)
    key = jax.random.key(4)
    on = dc.draw_on(key, np.arange(20_000), net)
    # Each detector on with probability 0.85: 20,000 draws give 0.85 +- 0.0025 (1 sigma);
    # 5 sigma bounds. Pairs of detectors are on together 0.85^2 of the time (independent).
    np.testing.assert_allclose(on.mean(0), 0.85, atol=5 * np.sqrt(0.85 * 0.15 / 20_000))
    assert np.mean(on[:, 0] & on[:, 3]) == pytest.approx(0.85**2, abs=5 * np.sqrt(0.72 * 0.28 / 20_000))
    # Event i's draw depends on i alone.
    np.testing.assert_array_equal(dc.draw_on(key, np.arange(5_000, 5_300), net), on[5_000:5_300])
    bits = dc.on_bits(on)
    np.testing.assert_array_equal(dc.bits_on(bits, net.n_det), on)
    assert np.all(bits[on.all(-1)] == dc.ALL_ON)


def test_bad_duty_cycles_are_named():
    det = js.network("ET").detectors[0]
    with pytest.raises(ValueError, match=r"duty_cycle of ET1 must lie in \[0.0, 1.0\]"):
        dataclasses.replace(det, duty_cycle=1.2)
    with pytest.raises(ValueError, match=r"duty_cycle must be a number in \[0.0, 1.0\]"):
        js.preset("C").replace(duty_cycle=-0.1)


def test_catalog_uses_the_detectors_that_were_on():
    cfg = js.preset("C-realistic").replace(n_events=60)
    cat = pipeline.simulate(cfg)
    net = dc.with_duty_cycle(js.network("ET"), 0.85)
    on = dc.bits_on(cat.detectors_on, net.n_det)
    assert 0 < np.mean(on.all(-1)) < 1  # some events were seen by fewer than three
    # The catalog's SNR and Fisher matrices are those of the detectors on, by hand.
    rho = np.asarray(js.snr(cat.params, net, per_detector=True))
    np.testing.assert_allclose(cat.snr, np.sqrt(np.sum(on * rho**2, -1)), rtol=1e-12)
    per = np.asarray(js.fisher_matrix(cat.params, net, per_detector=True))
    np.testing.assert_allclose(cat.fisher, np.einsum("nd,ndij->nij", on, per), rtol=1e-12)
    # The per-detector matrices sum to the network's.
    np.testing.assert_allclose(per.sum(1), np.asarray(js.fisher_matrix(cat.params, net)), rtol=1e-12)
    assert np.all(cat.snr > cfg.threshold)
    assert cat.metadata["duty_cycles"] == [0.85] * 3


def test_forecast_gradient_in_the_duty_cycle():
    # The expectation over the 2^3 states is smooth in each duty cycle: jax.grad against
    # central differences, h = 1e-5 (truncation ~h^2 ~ 1e-10 relative; round-off eps/h
    # ~ 1e-11; 1e-6 covers both). Fewer detectors on: fewer detections.
    cfg = js.preset("C-realistic").replace(n_events=500)
    design = js.Design.from_config(cfg, **GRID)
    sample = js.population_sample(cfg, jax.random.key(2), 128)
    fc, grad = js.forecast_gradient(design, sample, of="detected_fraction")

    def frac(p):
        d = eqx.tree_at(lambda x: x.network.detectors[1].duty_cycle, design, p)
        return float(dz.forecast(d, sample).detected_fraction)

    h = 1e-5
    fd = (frac(0.85 + h) - frac(0.85 - h)) / (2 * h)
    assert float(grad.network.detectors[1].duty_cycle) == pytest.approx(fd, rel=1e-6)
    assert fd > 0
    # Every detector always on: the paper's network, to rounding.
    paper = dz.forecast(
        js.Design.from_config(js.preset("C-full-budget").replace(n_events=500), **GRID), sample
    )
    ones = eqx.tree_at(lambda x: x.network, design, dc.with_duty_cycle(design.network, 1.0))
    np.testing.assert_allclose(float(dz.forecast(ones, sample).sigma_H0_over_H0),
                               float(paper.sigma_H0_over_H0), rtol=1e-12)  # fmt: skip
    assert float(fc.detected_fraction) < float(paper.detected_fraction)


def test_catalogs_agree_with_the_forecast_within_their_scatter():
    # The forecast's sample is the catalog's source stream (`population_sample` with the
    # catalog's key), so on the sources a catalog drew the forecast's expected number of
    # detections (hard cut, tau -> 0; the sum over states of each source's chance) differs
    # from the catalog's count only by the on/off draws: a sum of independent Bernoulli
    # deviates of variance sum p_i (1 - p_i). 4 sd. Without duty cycles the two agree
    # event by event (the same detected set).
    for seed in (1, 2):
        cfg = js.preset("C-realistic").replace(n_events=400, seed=seed)
        cat = pipeline.simulate(cfg)
        sample = js.population_sample(cfg, jax.random.key(seed), cat.n_drawn)
        terms = dz.forecast_terms(js.Design.from_config(cfg), sample, tau=1e-3)
        p = np.asarray(terms.weight).sum(0)
        assert abs(len(cat) - p.sum()) < 4 * np.sqrt(np.sum(p * (1 - p))), (len(cat), p.sum())
        # The events seen by all three are those the all-on state detects, drawn on.
        assert np.all(np.asarray(terms.snr)[0, cat.index] > cfg.threshold)
    paper = js.preset("C-full-budget").replace(n_events=400, seed=1)
    cat = pipeline.simulate(paper)
    sample = js.population_sample(paper, jax.random.key(1), cat.n_drawn)
    terms = dz.forecast_terms(js.Design.from_config(paper), sample, tau=1e-3)
    np.testing.assert_array_equal(np.nonzero(np.asarray(terms.snr)[0] > paper.threshold)[0], cat.index)
    # sigma(H0)/H0: the forecast on 8,192 sources against three catalogs of 400 events,
    # whose Fisher sigma(H0) scatters by ~5% between seeds (measured 0.0115-0.0133): 15%.
    base = js.preset("C-realistic").replace(n_events=400)
    fc = js.forecast(js.Design.from_config(base), js.population_sample(base, jax.random.key(7), 8192))
    sig = [
        pipeline.fisher_summary(pipeline.simulate(base.replace(seed=k)), base)["sigma_H0_over_H0"]
        for k in (1, 2, 3)
    ]
    assert np.mean(sig) == pytest.approx(float(fc.sigma_H0_over_H0), rel=0.15), (
        sig,
        float(fc.sigma_H0_over_H0),
    )


def test_joint_rates_expect_over_the_states():
    from jaxsiren.study import assemble

    cfg = js.preset("B-jet-gbm")
    paper = assemble.joint_rates_of(cfg, 4096)
    ones = assemble.joint_rates_of(cfg.replace(duty_cycle=1.0), 4096)
    cycled = assemble.joint_rates_of(cfg.replace(duty_cycle=0.85), 4096)
    # Duty cycle 1: every state but all-on has probability 0, the paper's rates exactly
    # (to the rounding of the per-detector sums).
    assert ones.gw_rate_per_yr == pytest.approx(paper.gw_rate_per_yr, rel=1e-12)
    assert ones.joint_rate_per_yr == pytest.approx(paper.joint_rate_per_yr, rel=1e-12)
    assert cycled.gw_rate_per_yr < paper.gw_rate_per_yr and cycled.joint_rate_per_yr < paper.joint_rate_per_yr
    assert np.isfinite(cycled.sigma_h0_over_h0_one_event)


def test_no_detector_on_is_infinite_not_nan():
    # A zero (d_L, v) block (no detector observed) gives sigma = inf, flagged singular,
    # with a finite gradient for the other events.
    fim = jnp.zeros((2, 2, 2)).at[1].set(jnp.array([[1e-4, 0.0], [0.0, 1e3]]))
    dl, v = jnp.array([1e3, 1e3]), jnp.array([0.9, 0.9])
    err = js.distance_error(fim, dl, v, js.FaceOnPrior(0.05))
    assert np.isinf(err.sigma[0]) and bool(err.singular[0]) and np.isfinite(err.sigma[1])
    grad = jax.grad(lambda f: js.distance_error(f, dl, v, js.FaceOnPrior(0.05)).sigma[1])(fim)
    assert np.all(np.isfinite(np.asarray(grad)))
