"""The GRB counterpart model: jets, instruments, detection probability, joint rates, the
implied inclination prior and catalogs that need a detected GRB."""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import integrate

import jaxsiren as js
from jaxsiren.analysis import rates, selection
from jaxsiren.sirens import counterpart
from jaxsiren.study import config

GBM = counterpart.instrument("Fermi-GBM")
XGIS = counterpart.instrument("THESEUS-XGIS")


def test_config_names_match_the_library():
    assert config.JETS == tuple(counterpart.JETS)
    assert config.JET_LOCAL_RATES == counterpart.JET_LOCAL_RATES
    assert config.INSTRUMENTS == tuple(counterpart.INSTRUMENTS)
    assert config.DEFAULT_LOCAL_RATE == rates.DEFAULT_LOCAL_RATE


def test_profiles():
    g, p = counterpart.jet("gaussian-gw170817"), counterpart.jet("power-law-salafia2023")
    assert float(counterpart.profile(g, g.theta_c)) == pytest.approx(math.exp(-0.5), rel=1e-14)
    # Power law: 1 inside the core, continuous at its edge, (theta/theta_c)^-alpha outside.
    assert float(counterpart.profile(p, 0.5 * p.theta_c)) == 1.0
    assert float(counterpart.profile(p, p.theta_c * (1 + 1e-12))) == pytest.approx(1.0, abs=1e-10)
    assert float(counterpart.profile(p, 3 * p.theta_c)) == pytest.approx(3.0**-p.alpha_l, rel=1e-13)
    # Gaussian: exp(-x^2/2) in x = theta/theta_c.
    assert float(counterpart.profile(g, 2 * g.theta_c)) == pytest.approx(math.exp(-2.0), rel=1e-13)
    assert float(counterpart.viewing_angle(-0.5)) == pytest.approx(math.acos(0.5))  # face-off folded


@pytest.mark.parametrize("inst", [GBM, XGIS], ids=lambda i: i.name)
def test_band_fraction_against_scipy(inst):
    """The k-correction's two Gauss-Legendre integrals against scipy.quad of the same spectrum
    (48 nodes in ln E over <4 decades of a smooth integrand: 1e-9 is far above its error)."""
    jet = counterpart.jet("power-law-salafia2023")
    z, ep = 1.3, 640.0
    a = jet.alpha_spec

    def n_e(e):
        return e**a * math.exp(-(2 + a) * e / ep)

    lo, hi = inst.band_kev
    moment = 0 if inst.flux == "photon" else 1
    num = integrate.quad(lambda e: e**moment * n_e(e), lo * (1 + z), hi * (1 + z), limit=200)[0]
    den = integrate.quad(lambda e: e * n_e(e), 1.0, 1e4, limit=200, points=[ep])[0]
    expect = num / den / (counterpart.KEV_ERG if moment == 0 else 1.0)
    assert float(counterpart.band_fraction(jet, inst, z, ep)) == pytest.approx(expect, rel=1e-9)


def test_detection_probability_limits_and_gradients():
    g = counterpart.jet("gaussian-gw170817")
    p = counterpart.jet("power-law-salafia2023")
    z, dl = 0.3, float(js.luminosity_distance(js.FlatLambdaCDM(67.8, 0.308), 0.3))
    v = np.cos(np.radians([0.0, 3.0, 6.0, 9.0, 12.0, 40.0, 90.0]))
    log_flux = np.log(g.l_core) + np.asarray(counterpart.log_peak_flux_per_core_luminosity(g, GBM, z, dl, v))
    hard = np.asarray(log_flux > np.log(GBM.threshold_64ms), float)
    assert 0 < hard.sum() < hard.size  # both sides of the cut are tested
    # tau -> 0 is the hard cut, wherever the flux is not within 1e-3 (in ln) of threshold.
    far = np.abs(log_flux - np.log(GBM.threshold_64ms)) > 1e-3
    soft = counterpart.detection_probability(g, GBM, z, dl, v, tau=1e-6, in_view=False)
    np.testing.assert_array_equal(np.asarray(soft)[far], hard[far])
    # A luminosity function: P(L_c > L_needed) = min(1, (L_needed / L_*)^(1 - A)).
    need = GBM.threshold_64ms / np.asarray(counterpart.peak_flux_per_core_luminosity(p, GBM, z, dl, v))
    expect = np.minimum(1.0, (need / p.l_core) ** (1 - p.lf_slope)) * GBM.efficiency
    got = counterpart.detection_probability(p, GBM, z, dl, v)
    np.testing.assert_allclose(np.asarray(got), expect, rtol=1e-12)

    # Gradients in z, d_L, v and the jet's parameters against central differences. The
    # function is smooth at these points (the LF kink at L_needed = L_* is avoided: 9 deg
    # is far in the wings); steps 1e-6 relative give truncation ~1e-12 and round-off
    # ~1e-10 relative, so 1e-6 is a safe tolerance. Values and gradients come from one
    # compiled program per jet (the differences use its values): a jitted f with an eager
    # jax.grad of it compiled three (value, forward and backward passes), ~2 s each.
    def f(x, jet):
        zz, dd, vv, tc, lc = x
        j = counterpart.Jet(jet.profile, tc, lc, jet.alpha_l, jet.lf_slope, jet.e_peak_kev,
                            jet.e_peak_slope, jet.alpha_spec)  # fmt: skip
        return counterpart.detection_probability(j, GBM, zz, dd, vv, tau=0.3)

    f_and_grad = jax.jit(jax.value_and_grad(f))
    for jet, angle in ((g, 8.0), (p, 9.0)):
        x0 = jnp.array([z, dl, math.cos(math.radians(angle)), jet.theta_c, jet.l_core])
        value, grad = f_and_grad(x0, jet)
        grad = np.asarray(grad)
        assert np.all(np.isfinite(grad)) and np.any(grad != 0)
        for i in range(5):
            h = 1e-6 * abs(float(x0[i]))
            e = jnp.zeros(5).at[i].set(h)
            fd = (float(f_and_grad(x0 + e, jet)[0]) - float(f_and_grad(x0 - e, jet)[0])) / (2 * h)
            assert grad[i] == pytest.approx(fd, rel=1e-6, abs=1e-12 * abs(float(value)) / h)
    # No NaN on axis (v = 1) or edge-on (v = 0): the arccos guard.
    for vv in (1.0, 0.0):
        x0 = jnp.array([z, dl, vv, g.theta_c, g.l_core])
        assert np.all(np.isfinite(np.asarray(f_and_grad(x0, g)[1])))


def test_bad_inputs_name_the_parameter():
    with pytest.raises(ValueError, match="theta_c"):
        counterpart.Jet("gaussian", -0.1, 1e51)
    with pytest.raises(ValueError, match="profile"):
        counterpart.Jet("top_hat", 0.1, 1e51)
    with pytest.raises(ValueError, match="unknown instrument"):
        counterpart.instrument("INTEGRAL")
    with pytest.raises(ValueError, match="band_kev"):
        counterpart.Instrument("x", (300.0, 50.0), 1.0, "photon", 0.5, 1.0, "")
    with pytest.raises(ValueError, match="jet and instrument go together"):
        config.preset("B").replace(jet="gaussian-gw170817")
    with pytest.raises(ValueError, match='prior "implied" needs'):
        config.preset("B").replace(prior="implied")
    with pytest.raises(ValueError, match="nuisance_prior.dl"):
        config.preset("B").replace(fisher="marginalised", nuisance_prior={"dl": 1.0})


def test_snr_is_a_quadratic_in_v(net_etce):
    """rho^2(v) = A (1+v^2)^2 + B v^2 exactly: the strain is (1+v^2) F+ + 2 i v Fx with real
    patterns. The reconstruction from `polarisation_snr2` (one pass) matches direct SNRs at
    any v to round-off (1e-10), so no term odd in v is missing."""
    ev = js.SourceParams(*(np.full(5, x) for x in (1.4, 0.249, 3000.0, 1.1, 2.0, 0.4, 0.5, 1000.0, 0.3)))
    quad = selection.snr_quadratic(ev, net_etce)
    v = np.array([0.0, 0.13, 0.5, 0.77, 0.999])
    direct = js.snr(js.SourceParams(*(np.asarray(getattr(ev, f)) for f in ("mc", "eta", "dl", "theta",
                    "phi", "psi")), v, np.asarray(ev.tc), np.asarray(ev.phic)), net_etce)  # fmt: skip
    np.testing.assert_allclose(
        np.asarray(selection.snr_at(quad, jnp.asarray(v)))[0], np.asarray(direct), rtol=1e-10
    )


def test_polarisation_fisher_is_the_fisher_matrix(net_etce):
    """The (d_L, v) block from the plus and cross SNR^2 (`polarisation_fisher`) against
    `fisher_matrix` of the full strain, Earth rotation on, at inclinations from face-on
    through edge-on to face-off: the same Gram matrix, so agreement to rounding (1e-12)."""
    rng = np.random.default_rng(4)
    n = 12
    v = np.concatenate([[1.0, 0.0, -1.0], rng.uniform(-1.0, 1.0, n - 3)])
    ev = js.SourceParams(mc=rng.uniform(1.2, 3.0, n), eta=rng.uniform(0.2, 0.25, n),
                         dl=rng.uniform(100, 3e4, n), theta=np.arccos(rng.uniform(-1, 1, n)),
                         phi=rng.uniform(0, 2 * np.pi, n),
                         psi=rng.uniform(0, np.pi, n), v=v, tc=rng.uniform(0, 86164, n),
                         phic=rng.uniform(0, 2 * np.pi, n))  # fmt: skip
    plus, cross = js.gw.network.polarisation_snr2(ev, net_etce)
    ours = np.asarray(js.gw.fisher.polarisation_fisher(plus, cross, ev.dl, ev.v))
    full = np.asarray(js.fisher_matrix(ev, net_etce))
    scale = np.abs(full).reshape(n, -1).max(1)[:, None, None]
    np.testing.assert_array_less(np.abs(ours - full) / scale, 1e-12)


def test_polarisation_gradients_and_inputs(net_etce):
    """Gradients of `polarisation_fisher` (in all four inputs) and of `polarisation_snr2`
    (in d_L and psi) against central differences; bad inputs are refused by name."""
    from jaxsiren.gw.fisher import polarisation_fisher
    from jaxsiren.gw.network import polarisation_snr2

    # A rational function of its inputs: h = 1e-6 relative gives truncation ~1e-12 and
    # rounding ~1e-10 relative; rtol 1e-7, and an absolute floor of 100x the differences'
    # rounding (eps |f| / h) for derivatives near zero. v = 1 (face-on) included: no NaN.
    def entries(x):
        f = polarisation_fisher(x[0], x[1], x[2], x[3])
        return f[0, 0] * 1e6 + f[0, 1] * 1e3 + f[1, 1]

    # Inside the ranges, and at their edges (no cross response, face-on), where central
    # differences in those two inputs would leave the ranges: only plus and d_L there.
    for x0, ks in (
        (np.array([400.0, 90.0, 2000.0, 0.4]), range(4)),
        (np.array([400.0, 0.0, 2000.0, 1.0]), (0, 2)),
    ):
        g = np.asarray(jax.jit(jax.grad(entries))(jnp.asarray(x0)))
        assert np.all(np.isfinite(g))
        for k in ks:
            h = 1e-6 * max(abs(x0[k]), 1.0)
            e = np.eye(4)[k] * h
            fd = (float(entries(x0 + e)) - float(entries(x0 - e))) / (2 * h)
            floor = 100 * np.finfo(float).eps * abs(float(entries(x0))) / h
            assert g[k] == pytest.approx(fd, rel=1e-7, abs=floor), k

    ev = js.SourceParams(mc=1.8, eta=0.249, dl=3000.0, theta=1.1, phi=2.0, psi=0.4, v=0.5, tc=1000.0,
                         phic=0.3)  # fmt: skip

    def total(x):  # P + 3 X as a function of (d_L, psi)
        plus, cross = polarisation_snr2(eqx.tree_at(lambda e: (e.dl, e.psi), ev, (x[0], x[1])), net_etce)
        return plus + 3.0 * cross

    x0 = np.array([3000.0, 0.4])
    g = np.asarray(jax.jit(jax.grad(total))(jnp.asarray(x0)))
    # P and X fall as 1/d_L^2 exactly: the d_L derivative is -2 (P + 3X) / d_L (rounding).
    assert g[0] == pytest.approx(-2.0 * float(total(x0)) / x0[0], rel=1e-10)
    # psi: h = 1e-4 rad, truncation ~h^2 ~ 1e-8 relative (the patterns are trigonometric).
    fd = (float(total(x0 + [0.0, 1e-4])) - float(total(x0 - [0.0, 1e-4]))) / 2e-4
    assert g[1] == pytest.approx(fd, rel=1e-6)

    with pytest.raises(ValueError, match="dl"):
        polarisation_fisher(1.0, 1.0, -5.0, 0.3)
    with pytest.raises(ValueError, match="cross"):
        polarisation_fisher(1.0, -1.0, 100.0, 0.3)
    with pytest.raises(ValueError, match="v = cos"):
        polarisation_fisher(1.0, 1.0, 100.0, 1.5)


def test_bns_rate_against_scipy(cosmo):
    """The all-sky rate's trapezoid (4001 points) against scipy.quad of the same integrand."""
    pop = js.Population(z_max=3.0)
    norm = float(js.sirens.population.merger_rate(cosmo, pop, 0.0))
    density = jax.jit(lambda z: js.sirens.population.redshift_density(cosmo, pop, z))
    f = lambda z: float(density(z)) / norm  # noqa: E731
    expect = 300.0 * 1e-9 * integrate.quad(f, 0.0, 3.0, limit=200)[0]
    # Trapezoid error ~ h^2 f''/12 ~ 1e-7 relative at h = 7.5e-4.
    assert float(rates.bns_rate_per_yr(cosmo, pop, 300.0)) == pytest.approx(expect, rel=1e-6)


@pytest.fixture(scope="module")
def joint(cosmo, net_etce):
    return rates.joint_rates(
        jax.random.key(3), network=net_etce, snr_threshold=12.0, jet=counterpart.jet("power-law-salafia2023"),
        instrument=GBM, cosmo=cosmo, population=js.Population(), n_sources=1024,
    )  # fmt: skip


def test_a_shared_gw_selection_gives_the_same_rates(joint, net_etce, cosmo):
    # The sources and SNRs of one network, shared between instruments, give what a
    # separate call gives (the same arrays: equal exactly); a selection made with another
    # key or network is refused, not silently reused.
    args = dict(network=net_etce, cosmo=cosmo, population=js.Population(), n_sources=1024)
    sel = selection.gw_selection(jax.random.key(3), **args)
    jet = counterpart.jet("power-law-salafia2023")
    case = dict(snr_threshold=12.0, jet=jet, instrument=GBM, selection=sel)
    shared = rates.joint_rates(jax.random.key(3), **case, **args)
    assert shared.to_dict() == joint.to_dict()
    np.testing.assert_array_equal(shared.prior.cdf, joint.prior.cdf)
    with pytest.raises(ValueError, match="selection was made for another"):
        rates.joint_rates(jax.random.key(4), **case, **args)
    with pytest.raises(ValueError, match="selection was made for another"):
        rates.joint_rates(jax.random.key(3), **case, **{**args, "network": js.network("ET")})


def test_joint_rates_are_consistent(joint):
    d = joint.to_dict()
    assert 0 < d["joint_rate_per_yr"] <= min(d["gw_rate_per_yr"], d["grb_rate_per_yr"]) * (1 + 1e-12)
    assert d["gw_rate_per_yr"] < d["bns_rate_per_yr"]
    assert d["years_to_1pct_H0"] == pytest.approx(d["events_to_1pct_H0"] / d["joint_rate_per_yr"])
    assert d["years_to_0.5pct_H0"] == pytest.approx(4 * d["years_to_1pct_H0"])
    # GRB-selected events are near face-on: half within a few core widths.
    assert 0.5 < d["iota_quantiles_deg"]["0.5"] < 10.0
    assert d["z_quantiles"]["0.1"] < d["z_quantiles"]["0.5"] < d["z_quantiles"]["0.9"]


def test_implied_prior_is_a_usable_prior(joint):
    prior = joint.prior
    assert float(prior.cdf[-1]) == pytest.approx(1.0) and float(prior.cdf[0]) == 0.0
    # Drawn by inverse CDF: the median of many draws is the table's median (1e4 draws: the
    # median's standard error is ~1% of the distribution's width; 3% tolerance).
    v = prior.v_from_deviate(jax.random.normal(jax.random.key(0), (10_000,)))
    median = float(np.interp(0.5, np.asarray(prior.cdf), np.asarray(prior.iota)))
    assert float(np.median(np.arccos(np.asarray(v)))) == pytest.approx(median, rel=0.03)
    # In distance_error: finite and positive for face-on-ish events.
    fim = np.array([[[1e-4, 2e-2], [2e-2, 50.0]]] * 3)
    err = js.distance_error(fim, np.full(3, 3000.0), np.array([1.0, 0.998, 0.99]), prior)
    assert np.all(np.isfinite(np.asarray(err.sigma))) and np.all(np.asarray(err.sigma) > 0)


def test_tabulated_prior_reproduces_the_jet_prior():
    """A `TabulatedPrior` of the Gaussian jet profile gives the same d_L errors as `JetPrior`
    (the table's linear interpolation of ln p on 2049 nodes: errors below 1e-5)."""
    s = 0.08
    iota = np.linspace(0.0, np.pi / 2, 2049)
    table = js.TabulatedPrior.from_density(iota, np.exp(-0.5 * (iota / s) ** 2))
    fim = np.array([[[1e-4, 2e-2], [2e-2, 50.0]], [[4e-5, 5e-3], [5e-3, 8.0]]])
    dl, v = np.array([3000.0, 6000.0]), np.array([0.997, 0.99])
    a = js.distance_error(fim, dl, v, table)
    b = js.distance_error(fim, dl, v, js.JetPrior(s))
    np.testing.assert_allclose(np.asarray(a.sigma), np.asarray(b.sigma), rtol=1e-5)


def test_catalog_needs_a_grb_and_records_the_fisher(cosmo, net_etce, joint):
    jet = counterpart.jet("power-law-salafia2023")
    cat = js.simulate_catalog(
        jax.random.key(5), network=net_etce, population=js.Population(), prior=joint.prior,
        inclination=js.FlatPrior(), cosmo=cosmo, snr_threshold=12.0, n_events=4, counterpart=(jet, GBM),
        nuisance_prior={"theta": 0.0, "phi": 0.0},
    )  # fmt: skip
    assert cat.metadata["counterpart"] == ["power_law", "Fermi-GBM"]
    assert cat.metadata["fisher"] == "marginalised"
    assert np.all(cat.snr > 12.0)
    p = np.asarray(counterpart.detection_probability(jet, GBM, cat.z, cat.dl, cat.v))
    assert np.all(p > 0)
    # Kept ones are rare: the acceptance is ~ the joint fraction (~2e-4), far below GW's.
    assert cat.acceptance_rate < 0.01
    # The recorded block is the marginalised one (sky known), below the paper's block.
    ev = js.SourceParams(
        *(getattr(cat, f) for f in ("mc", "eta", "dl", "theta", "phi", "psi", "v", "tc", "phic"))
    )
    assert all(np.array_equal(getattr(cat.params, f), getattr(ev, f)) for f in ("dl", "v", "phic"))
    full = js.fisher_matrix(ev, net_etce, js.PARAMETER_NAMES)
    m = js.marginal_fisher(full, js.PARAMETER_NAMES, prior={"theta": 0.0, "phi": 0.0})
    np.testing.assert_allclose(cat.fisher, np.asarray(m.fim), rtol=1e-12)
    assert np.all(cat.fisher[:, 0, 0] <= np.asarray(js.fisher_matrix(ev, net_etce))[:, 0, 0] * (1 + 1e-12))


def test_rates_cli_json(capsys, joint):
    """`jaxsiren rates --json` prints the documented keys, the host step's among them (BAT:
    its arcminutes need no GW sky area, whose Fisher program `tests/test_host.py` compiles);
    bad input is one clear error."""
    import json

    from jaxsiren import cli

    argv = [
        "--no-compile-cache",
        "rates",
        "--network",
        "ET+CE",
        "--instrument",
        "Swift-BAT",
        "--n-sources",
        "512",
        "--json",
    ]
    assert cli.main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    for key in (
        "joint_rate_per_yr",
        "years_to_1pct_H0",
        "z_quantiles",
        "iota_quantiles_deg",
        "host_rate_per_yr",
    ):
        assert key in out
    assert out["joint_rate_per_yr"] > out["host_rate_per_yr"] > 0 and out["years_to_1pct_H0"] > 0
    assert cli.main(["--no-compile-cache", "rates", "--instrument", "INTEGRAL"]) == 2
    assert "instrument must be one of" in capsys.readouterr().err


def test_joint_rates_are_shared_only_between_equal_inputs():
    from jaxsiren.study.assemble import same_joint_rates

    case = config.preset("B").replace(jet="power-law-salafia2023", instrument="Fermi-GBM", prior="implied")
    catalog = config.preset("B-jet-gbm")  # B's network, population and cosmology; another analysis
    assert same_joint_rates(case, catalog) and same_joint_rates(catalog, case)
    assert not same_joint_rates(case, catalog.replace(seed=1))
    assert not same_joint_rates(case, catalog.replace(instrument="THESEUS-XGIS"))
    assert not same_joint_rates(case, catalog.replace(H0=70.0))
    assert not same_joint_rates(config.preset("B"), catalog)  # no jet at all
