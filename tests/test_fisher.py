import importlib
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxsiren as js
from jaxsiren._compile import jit
from jaxsiren.constants import SIDEREAL_DAY_S

fisher = importlib.import_module("jaxsiren.gw.fisher")
network_module = importlib.import_module("jaxsiren.gw.network")


def event(**kw):
    base = dict(mc=1.45, eta=0.2475, dl=3000.0, theta=1.1, phi=2.3, psi=0.7, v=0.85, tc=4321.0, phic=0.4)
    return js.SourceParams(**{**base, **kw})


_pattern = jit(js.antenna_pattern)  # one program per detector, not ~40 eager operations


def v1_v2(v, fp, fc):
    q2 = (1 + v**2) ** 2 * fp**2 + 4 * v**2 * fc**2
    return (2 * v * (1 + v**2) * fp**2 + 4 * v * fc**2) / q2, 2 * (1 - v**2) * fp * fc / q2


@pytest.mark.parametrize("det", [js.et_triangle()[1], js.cosmic_explorer("AUS")], ids=lambda d: d.name)
def test_log_derivatives_match_the_paper(det):
    # Paper Eqs. derivativeD and derivativev, per detector and frequency, Earth turning.
    ev = event()
    f = jnp.geomspace(2.0, 1500.0, 40)
    wrt = ("dl", "v")

    def h(theta):
        return js.strain(fisher.with_parameters(ev, wrt, theta), det, f)

    x = fisher.parameter_values(ev, wrt)
    dlnh = jit(lambda x: jax.jacfwd(h)(x) / h(x)[:, None])(x)  # one program, not ~300 eager ones
    fp, fc = _pattern(det, ev.theta, ev.phi, ev.psi, ev.tc - js.time_to_merger(ev.mc, f))
    v1, v2 = v1_v2(ev.v, fp, fc)
    np.testing.assert_allclose(dlnh[:, 0], -1 / ev.dl, rtol=1e-12)
    np.testing.assert_allclose(dlnh[:, 1].real, v1, rtol=1e-10)
    np.testing.assert_allclose(dlnh[:, 1].imag, v2, rtol=1e-10, atol=1e-13)


def knot_gauss_legendre(curve, lo, hi, n=12):
    """Nodes and weights of n-point Gauss-Legendre in ln f on every table cell within [lo, hi].

    Independent of the library's product rule; exact for the log-log PSD up to the
    smoothness of the rest of the integrand inside one table cell (~0.003 in ln f).
    """
    knots = curve.log_f[(curve.log_f > np.log(lo)) & (curve.log_f < np.log(hi))]
    edges = np.concatenate([[np.log(lo)], knots, [np.log(hi)]])
    x, w = np.polynomial.legendre.leggauss(n)
    a, b = edges[:-1, None], edges[1:, None]
    u = (a + (b - a) * (x + 1) / 2).ravel()
    return np.exp(u), ((b - a) / 2 * w).ravel() * np.exp(u)


def test_dl_v_block_against_the_paper_integrals():
    # Paper Eq. Fisher_dv with frequency-dependent v1, v2 (rotating Earth), integrated
    # cell by cell of the PSD table with Gauss-Legendre; one ET and one CE detector.
    ev = event(dl=1500.0)
    for det in (js.et_triangle()[0], js.cosmic_explorer("USA")):
        net = js.network((det,), n_freq=801)
        fim = np.asarray(fisher.fisher_matrix(ev, net))
        curve = det.noise
        f, wf = knot_gauss_legendre(curve, max(1.0, curve.f_min), float(js.f_lso(ev)))
        h = np.asarray(jit(js.strain)(ev, det, jnp.asarray(f)))
        s = np.exp(np.interp(np.log(f), curve.log_f, curve.log_psd))
        t = ev.tc - np.asarray(js.time_to_merger(ev.mc, f))
        fp, fc = _pattern(det, ev.theta, ev.phi, ev.psi, t)
        v1, v2 = v1_v2(ev.v, np.asarray(fp), np.asarray(fc))
        w = 4 * np.abs(h) ** 2 / s * wf
        rho2 = w.sum()
        g_dv = -np.sum(w * v1) / ev.dl
        expect = np.array([[rho2 / ev.dl**2, g_dv], [g_dv, np.sum(w * (v1**2 + v2**2))]])
        # The 801-node rotating grid is good to ~1e-7 (benchmarks/README.md).
        np.testing.assert_allclose(fim, expect, rtol=2e-6)


def test_gamma_dldl_is_snr_squared_over_dl_squared(net_etce):
    ev = event()
    fim = fisher.fisher_matrix(ev, net_etce)
    rho = js.snr(ev, net_etce)
    assert float(fim[0, 0]) == pytest.approx(float(rho**2 / ev.dl**2), rel=1e-12)
    # ln d_L reparametrisation: Gamma[ln d, ln d] = rho^2 exactly.
    flog = fisher.fisher_matrix(ev, net_etce, wrt=("ln_dl", "iota"))
    assert float(flog[0, 0]) == pytest.approx(float(rho**2), rel=1e-12)
    # iota = arccos v: Gamma_iota,iota = sin^2(iota) Gamma_vv.
    assert float(flog[1, 1]) == pytest.approx(float(fim[1, 1]) * (1 - ev.v**2), rel=1e-12)


def test_phase_free_fisher_is_the_full_strain_fisher(net_etce):
    # Over parameters the phase does not depend on, fisher_matrix differentiates the strain
    # envelope; here the Jacobian of the full (phased) whitened strain gives the same
    # matrix. Two events a quarter day apart (the Earth turns in between). The two sums
    # differ by the rounding of |e^{i Phi}| = 1 (cos^2 + sin^2 of phases up to ~1e7 rad:
    # ~1e-16), so 1e-12 in units of the diagonal is round-off with margin. (The wrt are
    # those other tests here compile fisher_matrix for.)
    assert fisher.needs_phase(("dl", "tc")) and not fisher.needs_phase(("psi", "ln_dl", "iota"))
    for wrt in (("dl", "v"), ("ln_dl", "iota")):
        assert not fisher.needs_phase(wrt)

        @jit
        def phased(ev, wrt=wrt):
            def strains(x):
                moved = fisher.with_parameters(ev, wrt, x)
                return network_module.whitened_strain(moved, net_etce).reshape(-1)

            x0 = fisher.parameter_values(ev, wrt)
            return jax.jacfwd(strains)(x0), strains(x0)

        for tc in (100.0, SIDEREAL_DAY_S / 4):
            ev = jax.tree.map(jnp.asarray, event(tc=tc))
            jac, hw = phased(ev)
            expect = np.real(np.conj(jac).T @ jac)
            got = np.asarray(fisher.fisher_matrix(ev, net_etce, wrt=wrt))
            d = np.sqrt(np.diag(expect))
            np.testing.assert_allclose(got / np.outer(d, d), expect / np.outer(d, d), rtol=0, atol=1e-12)
            rho2 = float(jnp.sum(jnp.abs(hw) ** 2))
            assert float(js.snr(ev, net_etce)) ** 2 == pytest.approx(rho2, rel=1e-13)


@pytest.fixture(scope="module")
def full_fisher():
    net = js.network("ET+CE")
    ev = event(tc=120.0)  # small t_c: the phase 2 pi f t_c stays small, so FD round-off does too
    return net, ev, fisher.fisher_matrix(ev, net, wrt=fisher.ALL_PARAMETERS)


def test_full_fisher_against_finite_differences(full_fisher):
    net, ev, fim = full_fisher
    wrt = fisher.ALL_PARAMETERS
    x0 = fisher.parameter_values(ev, wrt)
    # Central-difference steps: each moves the phase by <~1e-3 rad at the top of the band
    # (error (2 pi f dt)^2/6 ~ 2e-7 for tc), yet stays far above the round-off of phases
    # of up to ~1e6 rad (eps * 1e6 rad / 1e-3 rad ~ 1e-7). mc, eta move the PN phase
    # (~1e4 rad at 10 Hz) by ~1e-4 rad.
    steps = jnp.array([1e-7, 1e-6, 1e-8 * float(ev.mc), 1e-8, 1e-6, 1e-6, 1e-6, 1e-6, 1e-6 * float(ev.dl)])

    @jit  # one program for the 18 evaluations, not ~4,000 eager operations each
    def strains(x):
        return network_module.whitened_strain(fisher.with_parameters(ev, wrt, x), net).reshape(-1)

    cols = []
    for i in range(len(wrt)):
        e = jnp.zeros(len(wrt)).at[i].set(steps[i])
        cols.append((strains(x0 + e) - strains(x0 - e)) / (2 * steps[i]))
    jac = jnp.stack(cols, axis=-1)
    fd = jnp.real(jnp.conj(jac).T @ jac)
    d = jnp.sqrt(jnp.diag(fim))
    # Compared in units of the diagonal (entries span ~20 decades); 1e-5 covers the
    # truncation and round-off estimates above with margin.
    np.testing.assert_allclose(fd / (d[:, None] * d[None, :]), fim / (d[:, None] * d[None, :]), atol=1e-5)
    unit = fim / (d[:, None] * d[None, :])
    np.testing.assert_allclose(unit, unit.T, atol=1e-12)


def test_parameter_order_and_chunking(full_fisher, net_etce):
    net, ev, fim = full_fisher
    wrt = fisher.ALL_PARAMETERS
    sub = fisher.fisher_matrix(ev, net, wrt=("v", "dl", "psi"))
    idx = [wrt.index(p) for p in ("v", "dl", "psi")]
    np.testing.assert_allclose(sub, fim[np.ix_(idx, idx)], rtol=1e-12)
    batch = jax.tree.map(lambda x: jnp.full(7, x), event())
    batch = js.SourceParams(**{**vars(batch), "tc": jnp.linspace(0, SIDEREAL_DAY_S, 7)})
    np.testing.assert_allclose(
        fisher.fisher_matrix(batch, net_etce, chunk_size=3), fisher.fisher_matrix(batch, net_etce), rtol=1e-13
    )


def test_stationary_flag_and_bad_wrt(net_et):
    ev = event()
    on, off = (fisher.fisher_matrix(ev, net_et, earth_rotation=r) for r in (True, False))
    assert not np.allclose(on, off, rtol=1e-3)
    with pytest.raises(ValueError, match="unknown Fisher parameter"):
        fisher.fisher_matrix(ev, net_et, wrt=("dl", "cos_iota"))
    with pytest.raises(ValueError, match="twice"):
        fisher.fisher_matrix(ev, net_et, wrt=("v", "iota"))


def test_face_on_is_finite_and_invert(net_etce):
    # At v = 1 the patterns' v-derivatives stay finite (no NaN through jacfwd).
    fim = fisher.fisher_matrix(event(v=1.0), net_etce, wrt=fisher.ALL_PARAMETERS)
    assert bool(jnp.all(jnp.isfinite(fim)))
    a = jnp.array([[4.0, 1e3], [1e3, 1e6]]) * jnp.array([[1.0, 1.0], [1.0, 1.0]]) + jnp.diag(
        jnp.array([0.0, 1e4])
    )
    inv = fisher.invert_fisher(a)
    np.testing.assert_allclose(inv.cov @ a, jnp.eye(2), atol=1e-10)
    assert float(inv.rel_error) < 1e-12
    assert math.isfinite(float(inv.rel_error))
