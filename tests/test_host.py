"""Host identification: which joint events yield a host redshift, checked against limits,
finite differences, the Swift short-GRB sample, and a brute-force mean over joint events."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsiren.analysis.grb_sky import redshift_fractions
from jaxsiren.cosmology import FlatLambdaCDM
from jaxsiren.sirens import counterpart, host
from jaxsiren.sirens.population import Population
from jaxsiren.study import assemble, config

GBM = counterpart.instrument("Fermi-GBM")
BAT = counterpart.instrument("Swift-BAT")
MODEL = host.HostModel()


def test_combined_area_tends_to_the_better_localisation():
    """1/Omega = 1/Omega_GW + 1/Omega_inst: symmetric, the smaller one when they differ by
    1e6 (to 1e-6 relative), an infinite area drops out, equal areas halve."""
    assert float(host.combined_area(1.0, 1e6)) == pytest.approx(1.0, rel=1.1e-6)
    assert float(host.combined_area(1e6, 1.0)) == pytest.approx(1.0, rel=1.1e-6)
    assert float(host.combined_area(jnp.inf, 3.0)) == 3.0
    assert float(host.combined_area(4.0, 4.0)) == pytest.approx(2.0, rel=1e-15)


def test_host_odds_limits():
    """Nearby and well localised: the optical search succeeds and the host is bright (odds ->
    association, all spectroscopic). Far: only the X-ray route is left, and the host is too
    faint for either redshift. GBM without a GW area: its ~500 deg^2 defeat the search."""
    near = host.host_odds(MODEL, GBM, 40.0, 1e-3)
    assert float(near.localised) == pytest.approx(1.0, abs=1e-6)
    assert float(near.spectroscopic) == pytest.approx(MODEL.association, rel=1e-6)
    far = host.host_odds(MODEL, BAT, 1e6, jnp.inf)
    assert float(far.localised) == pytest.approx(BAT.xray_followup, abs=1e-9)
    assert float(far.redshift) < 1e-12
    alone = host.host_odds(MODEL, GBM, 40.0, jnp.inf)
    assert float(alone.localised) < 1e-3
    # Spectroscopic never exceeds either kind together; all odds in [0, 1].
    dl = np.geomspace(10.0, 1e5, 50)
    o = host.host_odds(MODEL, BAT, dl, 5.0)
    for x in (o.localised, o.spectroscopic, o.photometric, o.redshift):
        assert np.all((np.asarray(x) >= 0) & (np.asarray(x) <= 1))


def test_host_odds_gradients_against_finite_differences(central_differences):
    """d P(redshift) / d(search area, kilonova magnitude, host magnitude, d_L, Omega_GW)
    against central differences: smooth compositions of Phi and a logistic, steps 1e-5
    relative (truncation ~1e-10, round-off ~1e-11); 1e-6 relative covers both."""

    def f(x):
        m = host.HostModel(search_area_deg2=x[0], kilonova_abs_mag=x[1], host_abs_mag=x[2])
        return host.host_odds(m, GBM, x[3], x[4]).redshift

    x0 = np.array([10.0, -16.0, -20.5, 800.0, 7.0])
    grad = np.asarray(jax.grad(f)(jnp.asarray(x0)))
    np.testing.assert_allclose(grad, central_differences(f, x0, 1e-5), rtol=1e-6, atol=1e-12)


def test_swift_redshift_fraction_against_the_observed():
    """The model's fraction of BAT short bursts with a host redshift (power-law preset, whose
    BAT redshifts have the observed median ~0.6) against 69/150 observed. The tolerance,
    0.15, is the observed fraction's binomial error (0.04) plus the model's own assumed
    magnitudes and depths, each uncertain by ~0.5 mag (~0.1 in the fraction)."""
    cosmo = FlatLambdaCDM(H0=67.66, Om=0.31)
    jet = counterpart.jet("power-law-salafia2023")
    anyz, spec = (float(x) for x in redshift_fractions(jet, BAT, cosmo, Population(), MODEL))
    assert anyz == pytest.approx(host.SWIFT_REDSHIFT_FRACTION, abs=0.15)
    assert spec <= anyz


def test_bad_host_model_names_the_field():
    with pytest.raises(ValueError, match="search_area_deg2"):
        host.HostModel(search_area_deg2=-1.0)
    with pytest.raises(ValueError, match="phot_depth_mag"):
        host.HostModel(spec_depth_mag=25.0, phot_depth_mag=24.0)
    with pytest.raises(ValueError, match="association"):
        host.HostModel(association=1.5)


@pytest.fixture(scope="module")
def bat_rates():
    cfg = config.Configuration(
        "r", network="ET+CE", jet="power-law-salafia2023", instrument="Swift-BAT", prior="implied"
    )
    sel = assemble.gw_selection_of(cfg, 4096)
    return cfg, sel


def test_host_step_resample_against_the_mean_over_all_joint_events(bat_rates):
    """BAT needs no GW area, so the host fraction can be computed exactly over every joint
    event (sum w p / sum w). There the resampling bound is the odds themselves, so every
    resampled event's scale x p is the same number and the bound-weighted estimator is
    exact whatever was drawn: it must agree to 1e-6 (the joint weights' float64 sums and
    the inclination grid's two evaluations of the same quantities)."""
    from jaxsiren.analysis import host_step as hs

    cfg, sel = bat_rates
    plain = assemble.joint_rates_of(cfg, 4096, selection=sel)
    with_host = assemble.joint_rates_of(cfg, 4096, selection=sel, host=MODEL)
    assert with_host.joint_rate_per_yr == plain.joint_rate_per_yr
    assert 0 < with_host.host_rate_per_yr < with_host.joint_rate_per_yr
    assert with_host.host.omega90_quantiles_deg2 == {}  # BAT's arcminutes suffice
    assert not hs.needs_gw_area(MODEL, BAT) and hs.needs_gw_area(MODEL, GBM)
    # Brute force over the same joint events: the selection's sources at their redshifts
    # (the odds do not depend on the inclination when no GW area enters).
    r = sel.weight
    dl = np.asarray(sel.params.dl)
    p = np.asarray(host.host_odds(MODEL, BAT, dl, jnp.inf).redshift)
    # Each source's joint weight from a host-free estimate of the same selection.
    w = _joint_weights(cfg, sel)
    exact = float(np.sum(w * r * p) / np.sum(w * r))
    assert with_host.host.fraction == pytest.approx(exact, rel=1e-6)
    assert np.isfinite(with_host.years_for(0.01)) and with_host.years_for(0.01) > 0


def test_gbm_host_step_uses_the_gw_area(bat_rates):
    """GBM's own ~550 deg^2 defeat the optical search, so its hosts come from the GW area:
    the areas are computed (finite quantiles on ET+CE, always on), the fraction lies
    between 0 and the bound with an exact position, and a network of ET alone, which
    localises worse, gives fewer hosts than ET+CE. 128 resampled events keep it quick."""
    cfg, _ = bat_rates
    cfg = cfg.replace(instrument="Swift-BAT").replace(instrument="Fermi-GBM")
    etce = assemble.joint_rates_of(cfg, 4096, host=MODEL, host_sources=128).host
    et = assemble.joint_rates_of(cfg.replace(network="ET"), 4096, host=MODEL, host_sources=128).host
    assert set(etce.omega90_quantiles_deg2) == {"0.5", "0.9"}
    assert all(np.isfinite(list(etce.omega90_quantiles_deg2.values())))
    assert 0 < et.fraction < etce.fraction < 1
    assert et.omega90_quantiles_deg2["0.5"] > etce.omega90_quantiles_deg2["0.5"]


def _joint_weights(cfg, sel):
    """Per source, the isotropic average of P_GW P_GRB (not x in-view), brute force on the
    inclination grid of `rates` from the SNR quadratic forms."""
    from jaxsiren.analysis import rates, selection

    jet, inst = assemble.counterpart_of(cfg)
    iota = np.linspace(0.0, np.pi / 2, rates.N_IOTA)
    v = np.cos(iota)
    snr = np.asarray(selection.snr_at(sel.quad, v))
    p_grb = np.asarray(
        counterpart.detection_probability(jet, inst, sel.z[:, None], np.asarray(sel.params.dl)[:, None], v,
                                          in_view=False)
    )  # fmt: skip
    return np.trapezoid(np.sin(iota) * (snr > cfg.threshold) * p_grb, iota, axis=-1)
