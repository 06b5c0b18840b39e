"""The short-GRB sky: burst rates per instrument, and jets calibrated on GRB 170817A and the
observed GBM and BAT rates."""

import dataclasses
import math

import jax
import numpy as np
import pytest

from jaxsiren.analysis import calibration, rates
from jaxsiren.analysis.grb_sky import grb_sky_rate
from jaxsiren.cosmology import FlatLambdaCDM
from jaxsiren.sirens import counterpart
from jaxsiren.sirens.population import Population

COSMO = FlatLambdaCDM(H0=67.66, Om=0.31)
POP = Population()
GBM = counterpart.instrument("Fermi-GBM")
BAT = counterpart.instrument("Swift-BAT")


def test_every_burst_seen_is_the_merger_rate_times_the_efficiency():
    """A jet too bright to miss: every burst triggers, so the sky rate is the instrument's
    efficiency times the merger rate of `bns_rate_per_yr` (a trapezoid on 4,001 nodes in
    z, against Gauss-Legendre in ln z here: 1e-4 is above both rules' errors)."""
    bright = counterpart.Jet("gaussian", 1.0, 1e60)
    got = float(grb_sky_rate(bright, GBM, COSMO, POP, 300.0))
    expect = GBM.efficiency * float(rates.bns_rate_per_yr(COSMO, POP, 300.0))
    assert got == pytest.approx(expect, rel=1e-4)


@pytest.mark.parametrize("name", sorted(counterpart.JETS))
def test_sky_rate_quadrature_converges(name):
    """The default grid (256 z x 513 theta) against one four times as dense in each. The
    luminosity function's kink at threshold (P = min(1, ...)) and a one-luminosity jet's
    steep edge in theta converge slowly (0.2% scatter between grids for the power-law jet);
    0.5% is far below the 15% errors of the observed rates the jets are fitted to."""
    j = counterpart.jet(name)
    for inst in (GBM, BAT):
        base = float(grb_sky_rate(j, inst, COSMO, POP, 200.0))
        dense = float(grb_sky_rate(j, inst, COSMO, POP, 200.0, n_z=1024, n_theta=2049))
        assert base == pytest.approx(dense, rel=5e-3)


def test_sky_rate_gradients_against_finite_differences(central_differences):
    """d rate / d(theta_c, l_core, R0) by autodiff against central differences. Steps: 1e-4
    relative in each input, where the rate's third derivative (smooth in each) leaves a
    truncation error ~1e-8 relative and float64 round-off ~1e-12/1e-4; 1e-5 covers both."""
    j = counterpart.jet("gaussian-gw170817")

    def f(x):
        jet = counterpart.Jet("gaussian", x[0], x[1], e_peak_kev=j.e_peak_kev, e_peak_slope=j.e_peak_slope)
        return grb_sky_rate(jet, GBM, COSMO, POP, x[2])

    x0 = np.array([j.theta_c, j.l_core, 163.5])
    grad = np.asarray(jax.grad(f)(jax.numpy.asarray(x0)))
    np.testing.assert_allclose(grad, central_differences(f, x0, 1e-4), rtol=1e-5)


@pytest.mark.parametrize("name", sorted(counterpart.JETS))
def test_shipped_presets_reproduce_the_observed_sky(name):
    """Every preset, with the R0 it ships with, meets the requirements: GRB 170817A's L_iso
    and E_p within x2, a GBM detection of its twin, BNS-origin rates no higher than the
    observed short-GRB rates, and the GBM/BAT ratio inside its observed 2-sigma range."""
    table, checks = calibration.assess(counterpart.jet(name), counterpart.JET_LOCAL_RATES[name])
    assert all(checks.values()), checks
    rows = {r["name"]: r for r in table}
    # The BNS-origin rates sit near 80% of the observed (the BNS fraction fitted to), not
    # at a bound: within the observed rates' 15% errors of it.
    for key in calibration.RATE_INSTRUMENTS:
        assert rows[key]["model"] / (calibration.BNS_FRACTION * rows[key]["observed"]) == pytest.approx(
            1, abs=0.2
        )


def test_published_parameters_fail_the_sky():
    """Before calibration (the sources' own numbers, R0 = 300) both jets predict more BNS
    bursts than GBM sees from all progenitors, and the power-law jet's E_p at 20 deg is
    ~14 keV: the checks can fail."""
    for name, fam in calibration.FAMILIES.items():
        _, checks = calibration.assess(*fam.published())
        assert not checks["BNS-origin GBM rate <= all short GRBs GBM sees"], name
    _, checks = calibration.assess(*calibration.FAMILIES["power-law-salafia2023"].published())
    assert not checks["E_p(20 deg) within x2 of GRB 170817A's"]


def test_calibration_recovers_the_shipped_preset_and_reports_impossible_targets():
    """The fit of the Gaussian family lands on the shipped preset, with a good chi^2: every
    coordinate within 1% of its fit error (the preset is the fit rounded to 4 digits, 1e-4
    in the logarithms, against errors of 0.07-1.3). A GBM rate 10x the observed (BAT kept) cannot be
    met with the family's priors, and the fit says so instead of returning a jet silently."""
    name = "gaussian-gw170817"
    cal = calibration.calibrate(name)
    assert cal.converged and not cal.problems, cal.problems
    fam = calibration.FAMILIES[name]
    shipped = fam.coordinates(counterpart.jet(name), counterpart.JET_LOCAL_RATES[name])
    fitted = fam.coordinates(cal.jet, cal.local_rate)
    errors = np.array([cal.errors[q.name] for q in fam.parameters])
    assert np.all(errors > 0) and np.all(np.isfinite(errors))
    np.testing.assert_array_less(np.abs(fitted - shipped), 0.01 * errors)
    assert math.isfinite(cal.chi2) and cal.dof == 2
    key = "Fermi-GBM short GRBs [1/yr]"
    absurd = {key: dataclasses.replace(calibration.OBSERVED[key], value=400.0)}
    with pytest.raises(ValueError, match="cannot meet its targets") as err:
        calibration.calibrate(name, observed=absurd, strict=True)
    assert "Fermi-GBM short GRBs [1/yr]: pull" in str(err.value) and "GBM/BAT ratio" in str(err.value)


def test_bad_calibration_inputs_name_the_field():
    with pytest.raises(ValueError, match="unknown jet family"):
        calibration.calibrate("top-hat")
    with pytest.raises(ValueError, match="bns_fraction"):
        calibration.calibrate("gaussian-gw170817", bns_fraction=1.5)
    with pytest.raises(ValueError, match="unknown observation"):
        calibration.calibrate(
            "gaussian-gw170817", observed={"x": calibration.OBSERVED["E_p(GRB 170817A) [keV]"]}
        )
    with pytest.raises(ValueError, match="timescale_s"):
        counterpart.Instrument("x", (15.0, 150.0), 1.0, "photon", 0.1, 0.9, "", timescale_s=0.0)
    with pytest.raises(ValueError, match="xray_followup"):
        counterpart.Instrument("x", (15.0, 150.0), 1.0, "photon", 0.1, 0.9, "", xray_followup=1.5)
    with pytest.raises(ValueError, match="localisation_deg2"):
        counterpart.Instrument("x", (15.0, 150.0), 1.0, "photon", 0.1, 0.9, "", localisation_deg2=-1.0)
    with pytest.raises(ValueError, match="e_peak_slope"):
        counterpart.Jet("gaussian", 0.1, 1e51, e_peak_slope=-0.5)


def test_threshold_timescale_scaling():
    """A threshold quoted on 20 ms is sqrt(20/64) of itself on 64 ms (background-limited)."""
    assert BAT.threshold_64ms == pytest.approx(1.5 * math.sqrt(0.020 / 0.064), rel=1e-14)
    assert GBM.threshold_64ms == GBM.threshold
