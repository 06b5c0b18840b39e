"""The error budget: lensing, peculiar velocities and host redshifts.

Independent references: scipy quadrature of d_L(z) and H(z) evaluated in numpy, the
published formulas written out again in numpy, a first-principles perturbation of the
observed redshift and distance, the Hubble-flow limit, and central finite differences.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import quad

import jaxsiren as js
from jaxsiren.constants import C_KM_S
from jaxsiren.sirens import error_budget as eb
from jaxsiren.study import design as dz

H0, OM = 67.8, 0.308
Z = np.array([0.01, 0.05, 0.1, 0.3, 1.0, 2.0, 5.0])


def _hubble(z):
    return H0 * np.sqrt(OM * (1 + z) ** 3 + 1 - OM)


def _dl(z):
    """d_L [Mpc] of flat Lambda-CDM by scipy quadrature (independent of jaxsiren's nodes)."""
    return (1 + z) * quad(lambda x: C_KM_S / _hubble(x), 0.0, z, epsabs=0, epsrel=1e-13)[0]


DL = np.array([_dl(z) for z in Z])


def test_lensing_fit_and_delensing():
    # The paper's Eq. for sigma_lens (Tamanini et al. 2016), in numpy; delensing f scales it by 1 - f.
    fit = 0.066 * ((1 - (1 + Z) ** -0.25) / 0.25) ** 1.8 * DL
    np.testing.assert_allclose(eb.lensing_error(Z, DL), fit, rtol=1e-14)
    np.testing.assert_allclose(eb.lensing_error(Z, DL, 0.3), 0.7 * fit, rtol=1e-14)
    assert float(eb.sigma_dl_0(1000.0, 20.0)) == 100.0
    assert float(eb.total_error(3.0, 4.0)) == 5.0


def test_kocsis_form_against_the_published_formula(cosmo):
    # Kocsis et al. 2006 / Tamanini et al. 2016: sigma_pv/d_L = [1 + c(1+z)/(H d_L)] v/c,
    # with H and d_L from numpy and scipy: agreement to the quadrature's 1e-12.
    v = 500.0
    published = (1 + C_KM_S * (1 + Z) / (_hubble(Z) * DL)) * v / C_KM_S * DL
    ours = eb.peculiar_velocity_error(Z, DL, js.hubble_parameter(cosmo, Z), v, "kocsis")
    np.testing.assert_allclose(ours, published, rtol=1e-12)


def test_hui_greene_form_is_the_first_order_perturbation(cosmo):
    # From first principles: a host receding at v has 1 + z = (1 + zbar)(1 + v/c) and a GW
    # distance dbar(zbar)(1 + v/c)^2; the error of reading d_L at the observed z is their
    # difference from dbar(z). Central difference in v = +-5 km/s (second order: (v/c)^2 ~
    # 3e-10 relative; scipy's d_L to 1e-13 over a 1.7e-5 relative step: 1e-8), so 1e-6.
    dv = 5.0
    for z, dl in zip(Z, DL, strict=True):

        def shift(v, z=z, dl=dl):
            zbar = (1 + z) / (1 + v / C_KM_S) - 1
            return _dl(zbar) * (1 + v / C_KM_S) ** 2 - dl

        slope = (shift(dv) - shift(-dv)) / (2 * dv)  # d(d_L)/dv [Mpc per km/s]
        ours = eb.peculiar_velocity_error(z, dl, js.hubble_parameter(cosmo, z), 1.0, "hui-greene")
        assert float(ours) == pytest.approx(abs(slope), rel=1e-6), z


@pytest.mark.parametrize("form", eb.PECULIAR_VELOCITY_FORMS)
def test_one_event_sigma_h0_is_vp_over_the_hubble_velocity(form, cosmo):
    # sigma_inst = 0 and v_p alone: one event's sigma(H0)/H0 = sigma_pv/d_L (d_L ~ 1/H0), which
    # tends to v_p/(cz) as z -> 0; both forms differ from it at O(z) (the 1 - q0 and Doppler
    # terms), so at z = 1e-3 the agreement is to 2z.
    z = np.array([1e-3])
    budget = js.ErrorBudget(v_pec_km_s=300.0, delensing=1.0, form=form)  # lensing removed
    dl = js.luminosity_distance(cosmo, z)
    sigma = budget.errors(cosmo, z, dl).peculiar_velocity
    total = budget.total_at(0.0, z, dl, eb.distance_derivative(cosmo, z), js.hubble_parameter(cosmo, z))
    assert float(total[0]) == pytest.approx(float(sigma[0]), rel=1e-15)  # sqrt(x^2): one rounding
    s = js.fisher_sigmas(cosmo, z, total, params=("H0",))
    assert float(s[0]) / H0 == pytest.approx(300.0 / (C_KM_S * 1e-3), rel=2e-3)


def test_redshift_term_against_scipy(cosmo):
    # d d_L/dz = D_C + (1+z) c/H (flat), from scipy; autodiff through jaxsiren's quadrature
    # agrees to its 1e-12, and sigma_z(z)^2 = spec^2 + (z0 (1+z))^2.
    ddl = DL / (1 + Z) + (1 + Z) * C_KM_S / _hubble(Z)
    np.testing.assert_allclose(eb.distance_derivative(cosmo, Z), ddl, rtol=1e-12)
    ours = js.ErrorBudget(sigma_z=1e-3, sigma_z0_phot=0.03).errors(cosmo, Z, DL).redshift
    np.testing.assert_allclose(ours, ddl * np.sqrt(1e-6 + (0.03 * (1 + Z)) ** 2), rtol=1e-12)


def test_the_paper_budget_is_lensing_alone_bit_for_bit(cosmo):
    sigma_inst = 0.01 * DL
    budget = js.ErrorBudget()
    e = budget.errors(cosmo, Z, DL)
    assert np.all(np.asarray(e.peculiar_velocity) == 0) and np.all(np.asarray(e.redshift) == 0)
    total = budget.total_at(
        sigma_inst, Z, DL, eb.distance_derivative(cosmo, Z), js.hubble_parameter(cosmo, Z)
    )
    np.testing.assert_array_equal(total, eb.total_error(sigma_inst, eb.lensing_error(Z, DL)))


def test_budget_validation():
    for field, bad in (
        ("v_pec_km_s", -1.0),
        ("sigma_z", -1e-3),
        ("sigma_z0_phot", np.nan),
        ("delensing", 1.5),
    ):
        with pytest.raises(ValueError, match=field):
            js.ErrorBudget(**{field: bad})
    with pytest.raises(ValueError, match="form"):
        js.ErrorBudget(form="linear")
    with pytest.raises(ValueError, match="error_budget.v_pec_km_s"):
        js.preset("B").replace(error_budget={"v_pec_km_s": -5.0})
    with pytest.raises(ValueError, match="unknown error_budget"):
        js.preset("B").replace(error_budget={"vp": 500.0})


def test_error_budget_toml_round_trip(tmp_path):
    cfg = js.preset("B-full-budget").replace(error_budget={"v_pec_km_s": 400.0, "sigma_z0_phot": 0.03})
    path = tmp_path / "b.toml"
    path.write_text(cfg.to_toml())
    back = js.load_configuration(path)
    assert back.error_budget == {"v_pec_km_s": 400.0, "sigma_z0_phot": 0.03}
    budget = js.assemble.error_budget_of(back)
    assert float(budget.v_pec_km_s) == 400.0 and float(budget.sigma_z) == 0.0


def test_forecast_gradient_reaches_every_budget_leaf():
    # jax.grad of sigma(H0)/H0 with respect to each leaf of the design's error budget, against
    # central differences. h = 1e-5 of each leaf's value: truncation h^2 f'''/6 ~ 1e-10 f,
    # round-off eps f/h ~ 1e-11 f; 1e-5 relative covers both (the same argument as
    # tests/test_design.py). The budget is away from zero (at 0 every derivative is 0).
    cfg = js.preset("C").replace(n_events=500)
    budget = js.ErrorBudget(v_pec_km_s=400.0, sigma_z=3e-4, sigma_z0_phot=0.01, delensing=0.3)
    design = eqx.tree_at(lambda d: d.error_budget, js.Design.from_config(cfg, n_freq=41), budget)
    sample = js.population_sample(cfg, jax.random.key(3), 128)
    _, grad = js.forecast_gradient(design, sample)
    fn = jax.jit(lambda d: dz.forecast(d, sample).sigma_H0_over_H0)
    for field in ("v_pec_km_s", "sigma_z", "sigma_z0_phot", "delensing"):
        get = lambda d, f=field: getattr(d.error_budget, f)  # noqa: E731
        x = float(get(design))
        h = 1e-5 * x
        fd = float(fn(eqx.tree_at(get, design, x + h)) - fn(eqx.tree_at(get, design, x - h))) / (2 * h)
        ad = float(get(grad))
        assert np.isfinite(ad) and ad == pytest.approx(fd, rel=1e-5), field
    # More peculiar velocity, more redshift error: a worse forecast; more delensing: better.
    assert float(grad.error_budget.v_pec_km_s) > 0 > float(grad.error_budget.delensing)
    # At the paper's budget (every term but lensing 0) each error enters sigma_tot squared,
    # so its first derivative is exactly 0: finite, not the NaN of sqrt at 0.
    _, grad0 = js.forecast_gradient(js.Design.from_config(cfg, n_freq=41), sample)
    for field in ("v_pec_km_s", "sigma_z", "sigma_z0_phot"):
        assert float(getattr(grad0.error_budget, field)) == 0.0, field
    assert np.isfinite(float(grad0.error_budget.delensing))


def test_full_budget_catalog_adds_its_terms(cosmo):
    cfg = js.preset("C-full-budget").replace(n_events=40)
    from jaxsiren.study import pipeline

    full, paper = pipeline.simulate(cfg), pipeline.simulate(js.preset("C").replace(n_events=40))
    # The same events and noise deviates; sigma_tot gains the two terms in quadrature.
    np.testing.assert_array_equal(full.index, paper.index)
    assert np.all(paper.sigma_pv == 0) and np.all(paper.sigma_redshift == 0)
    expect = np.sqrt(paper.sigma_tot**2 + full.sigma_pv**2 + full.sigma_redshift**2)
    np.testing.assert_allclose(full.sigma_tot, expect, rtol=1e-13)
    pull_full = (full.d_obs - full.dl) / full.sigma_tot
    pull_paper = (paper.d_obs - paper.dl) / paper.sigma_tot
    np.testing.assert_allclose(pull_full, pull_paper, rtol=1e-10)
    budget = js.ErrorBudget.full()
    np.testing.assert_allclose(
        full.sigma_pv, budget.errors(cosmo, full.z, full.dl).peculiar_velocity, rtol=1e-13
    )
    assert full.metadata["error_budget"]["v_pec_km_s"] == 500.0
    assert jnp.all(full.sigma_pv > 0)
