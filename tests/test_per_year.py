"""sigma(H0) per year of observing: the catalog size from the rate, the selection, the duty
cycles and the counterpart's chance (`Design.observing_years`).

Independent references: the fixed-N forecast at the same N (an identity), the all-sky
rate by scipy quadrature, the joint rates' own GRB fraction, and central differences.
"""

import equinox as eqx
import jax
import numpy as np
import pytest
from scipy.integrate import quad

import jaxsiren as js
from jaxsiren.study import design as dz

GRID = {"n_freq": 41}


@pytest.fixture(scope="module")
def per_year():
    cfg = js.preset("C-realistic")
    design = js.Design.from_config(cfg, observing_years=2.0, counterpart_fraction=0.01, **GRID)
    return cfg, design, js.population_sample(cfg, jax.random.key(4), 256)


def test_catalog_size_is_rate_time_selection_and_counterpart(per_year):
    cfg, design, sample = per_year
    fc = dz.forecast(design, sample)
    # N = R0 T (mergers per yr per unit R0) x detected fraction x counterpart fraction.
    n = 300.0 * 2.0 * float(sample.mergers_per_yr_per_local_rate) * float(fc.detected_fraction) * 0.01
    assert float(fc.n_events) == pytest.approx(n, rel=1e-12)
    # The same N as a fixed-size catalog gives the same forecast, to rounding.
    fixed = eqx.tree_at(lambda d: d.n_events, js.Design.from_config(cfg, **GRID), float(fc.n_events))
    ref = dz.forecast(fixed, sample)
    assert float(ref.sigma_H0_over_H0) == pytest.approx(float(fc.sigma_H0_over_H0), rel=1e-12)
    # Twice the time, sqrt(2) less error.
    twice = eqx.tree_at(lambda d: d.observing_years, design, 4.0)
    ratio = float(fc.sigma_H0_over_H0) / float(dz.forecast(twice, sample).sigma_H0_over_H0)
    assert ratio == pytest.approx(np.sqrt(2.0), rel=1e-12)


def test_mergers_per_year_against_scipy():
    # All-sky BNS mergers per observer-frame year per unit local rate: the population's
    # R_m(z)/R_m(0) dV_C/dz/(1+z) integrated by scipy (jaxsiren integrates by trapezoid
    # on 4,001 nodes: 1e-5 relative is its error bound on this smooth integrand).
    from jaxsiren.sirens.population import merger_rate, redshift_density
    from jaxsiren.study.assemble import cosmology_of, population_of

    cfg = js.preset("C")
    cosmo, pop = cosmology_of(cfg), population_of(cfg)
    sample = js.population_sample(cfg, jax.random.key(0), 8)
    r0 = float(merger_rate(cosmo, pop, 0.0))
    integrand = lambda z: float(redshift_density(cosmo, pop, z)) / r0  # noqa: E731
    ref = quad(integrand, 0.0, float(pop.z_max), limit=200)[0] * 1e-9
    assert float(sample.mergers_per_yr_per_local_rate) == pytest.approx(ref, rel=1e-5)


def test_per_year_gradients_against_finite_differences(per_year):
    # d sigma(H0)/H0 with respect to T, R0, the counterpart fraction and one duty cycle.
    # h = 1e-5 of each value: truncation ~1e-10 and round-off ~1e-11 relative; 1e-6.
    # sigma ~ N^-1/2 and N is linear in T, R0 and f_c, so those three derivatives are
    # -sigma/(2x) exactly: checked too.
    _, design, sample = per_year
    fc, grad = js.forecast_gradient(design, sample)
    sigma = float(fc.sigma_H0_over_H0)

    def value(d):
        return float(dz.forecast(d, sample).sigma_H0_over_H0)

    for get in (
        lambda d: d.observing_years,
        lambda d: d.local_rate,
        lambda d: d.counterpart_fraction,
        lambda d: d.network.detectors[0].duty_cycle,
    ):
        x = float(get(design))
        h = 1e-5 * x
        fd = (value(eqx.tree_at(get, design, x + h)) - value(eqx.tree_at(get, design, x - h))) / (2 * h)
        assert float(get(grad)) == pytest.approx(fd, rel=1e-6)
    for get in (lambda d: d.observing_years, lambda d: d.local_rate, lambda d: d.counterpart_fraction):
        assert float(get(grad)) == pytest.approx(-sigma / (2 * float(get(design))), rel=1e-9)
    _, dn = js.forecast_gradient(design, sample, of="n_events")
    assert float(dn.observing_years) == pytest.approx(float(fc.n_events) / 2.0, rel=1e-12)


def test_per_year_needs_a_counterpart():
    cfg = js.preset("C")
    with pytest.raises(ValueError, match="counterpart_fraction in"):
        js.Design.from_config(cfg, observing_years=1.0, **GRID)
    with pytest.raises(ValueError, match="observing_years"):
        js.Design.from_config(cfg, observing_years=-1.0, counterpart_fraction=0.1, **GRID)
    with pytest.raises(ValueError, match="counterpart_fraction must lie"):
        js.Design.from_config(cfg, observing_years=1.0, counterpart_fraction=1.5, **GRID)
    base = js.Design.from_config(cfg, **GRID)
    with pytest.raises(ValueError, match="n_events or observing_years"):
        js.Design(base.network, base.sigma_v, base.sigma_iota, base.snr_threshold, None)


def test_per_year_with_a_counterpart_model():
    # With a jet and an instrument the GRB's detection probability is inside the detected
    # fraction: no counterpart_fraction needed. The expected joint events per year agree
    # with the joint rates' (the same population, jet and instrument, each counting the
    # instrument's sky fraction and duty cycle) within the Monte Carlo scatter. The
    # forecast draws one inclination per source where the rates integrate over it, so
    # few sources carry the GRB-selected weight: its relative sd is 1/sqrt(n_eff), n_eff =
    # (sum w)^2 / sum w^2 (~10 of 16,384 tilted sources for ET and Fermi-GBM, measured);
    # 4 of them, with the rates' own scatter (tens of effective sources of 8,192) inside.
    from jaxsiren.study import assemble

    cfg = js.preset("D-jet-gbm").replace(implied_prior_sources=2048)
    design = js.Design.from_config(cfg, observing_years=1.0, **GRID)
    sample = js.population_sample(cfg, jax.random.key(1), 16384, tilt=True)
    fc = dz.forecast(design, sample, tau=1e-3)
    w = np.asarray(dz.forecast_terms(design, sample, tau=1e-3).weight).sum(0) * np.asarray(sample.importance)
    n_eff = w.sum() ** 2 / np.sum(w**2)
    rates = assemble.joint_rates_of(cfg, 8192)
    n = float(fc.n_events)
    assert abs(n / rates.joint_rate_per_yr - 1) < 4 / np.sqrt(n_eff), (n, rates.joint_rate_per_yr, n_eff)
    assert np.isfinite(float(fc.sigma_H0_over_H0))


def test_design_cli_per_year(tmp_path):
    # `jaxsiren design --per-year`: the optimiser at a fixed observing time; the initial
    # catalog size in design.json is the per-year forecast's own N.
    import json

    from jaxsiren import cli

    out = tmp_path / "d"
    per_year = ["--per-year", "2", "--counterpart-fraction", "1e-3"]
    small = ["--n-sources", "64", "--starts", "1", "--scan-points", "3"]
    args = ["--quiet", "design", "C", *per_year, "--free", "sigma_v", *small, "--out", str(out)]
    assert cli.main(args) == 0
    res = json.loads((out / "design.json").read_text())
    design = js.Design.from_config(js.preset("C"), observing_years=2.0, counterpart_fraction=1e-3)
    fc = dz.forecast(design, js.population_sample(js.preset("C"), jax.random.key(0), 64))
    assert res["initial"]["n_events"] == pytest.approx(float(fc.n_events), rel=1e-10)
    assert "2 yr of observing" in (out / "DESIGN.md").read_text()
    # No counterpart model and no fraction: refused (exit 2) before anything is computed.
    assert (
        cli.main(
            ["--quiet", "design", "C", "--per-year", "1", "--free", "sigma_v", "--out", str(tmp_path / "e")]
        )
        == 2
    )
    assert not (tmp_path / "e").exists()
