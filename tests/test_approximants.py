"""Waveforms by name: jaxsiren's TaylorF2 against ripple's, the stationary-phase t(f) by
autodiff against its analytic form, ripple's IMR models through the network (quadrature,
derivatives, limits) and the errors a user gets."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxsiren as js
from jaxsiren.constants import EULER_GAMMA, MSUN_S
from jaxsiren.gw import approximants as ap
from jaxsiren.gw.fisher import fisher_matrix
from jaxsiren.gw.psd import inverse_asd
from jaxsiren.gw.waveform import amplitude, f_lso, pn_phase

BNS = dict(mc=1.2 * 1.02, eta=0.2496, dl=90.0, theta=1.0, phi=2.0, psi=0.3, v=0.8, tc=100.0, phic=0.4)
BBH = dict(mc=26.1 * 1.5, eta=0.25, dl=2500.0, theta=1.0, phi=2.0, psi=0.3, v=0.5, chi1=0.1, chi2=0.05)


def test_taylor_f2_matches_ripple_taylor_f2():
    from ripplegw.conversions import Mc_eta_to_ms
    from ripplegw.waveforms.cbc.Taylor.TaylorF2 import _phase_of, gen_TaylorF2

    ev = js.SourceParams(mc=1.3, eta=0.24, dl=400.0, theta=1.0, phi=2.0, psi=0.3, v=0.5)
    f = jnp.geomspace(2.0, float(f_lso(ev)), 2000)
    h = gen_TaylorF2(
        f, jnp.array([1.3, 0.24, 0.0, 0.0, 0.0, 0.0, 400.0, 0.0, 0.0]), 20.0, use_lambda_tildes=False
    )
    # Same conventions: our A f^(-7/6) is |h0|/2 (we put (1+v^2) and 2v on the patterns,
    # LAL (1+v^2)/2 and v), both the Newtonian amplitude: equal to rounding.
    np.testing.assert_allclose(np.abs(h) / 2.0, amplitude(ev) * f ** (-7.0 / 6.0), rtol=1e-13)
    # ripple's phase (LAL's sign, e^{-i phase}) against ours (e^{+i Phi}): the same 3.5PN
    # series once the differences are removed, all constant in f: ripple's negative
    # amplitude (pi), phi_c set at f_ref = 20 Hz, the -pi/4 we write, and our psi_5's
    # ln(x/x_LSO) where LAL's is ln(x) (a constant at 2.5PN). No linear term: both date the
    # same t_c. Residual 1e-9 rad of a 5e5 rad phase: float64 rounding of the sum.
    m1, m2 = Mc_eta_to_ms(jnp.array([1.3, 0.24]))
    theirs = -np.asarray(
        _phase_of(f, jnp.array([m1, m2, 0.0, 0.0, 0.0, 0.0]), jnp.array([400.0, 0.0, 0.0]), 20.0)
    )
    diff = theirs - np.asarray(pn_phase(ev.mc, ev.eta, f))
    fit = np.polynomial.polynomial.polyfit(np.asarray(f), diff, 1)
    assert abs(fit[1]) < 1e-9  # rad/Hz: no time shift
    assert np.ptp(diff) < 1e-8


def _analytic_tf2_time(mc, eta, f):
    """t(f) - t_c [s] of the 3.5PN TaylorF2 phase by hand: Psi'(f)/2 pi with
    Psi = 3/(128 eta x^5) sum psi_k x^k, x = (pi M f)^(1/3), dx/df = x/(3 f), and the
    logarithms of psi_5 and psi_6 differentiated too."""
    m = mc * eta**-0.6 * MSUN_S
    x = (np.pi * m * f) ** (1 / 3)
    pi = np.pi
    c5 = pi * (38645 / 756 - 65 / 9 * eta)
    psi = {
        0: 1.0,
        2: 3715 / 756 + 55 / 9 * eta,
        3: -16 * pi,
        4: 15293365 / 508032 + 27145 / 504 * eta + 3085 / 72 * eta**2,
        6: 11583231236531 / 4694215680 - 640 / 3 * pi**2 - 6848 / 21 * EULER_GAMMA
        + eta * (-15737765635 / 3048192 + 2255 / 12 * pi**2) + 76055 / 1728 * eta**2
        - 127825 / 1296 * eta**3 - 6848 / 21 * (np.log(4) + np.log(x)),
        7: pi * (77096675 / 254016 + 378515 / 1512 * eta - 74045 / 756 * eta**2),
    }  # fmt: skip
    series = sum((k - 5) * c * x ** (k - 5) for k, c in psi.items())
    logs = 3 * c5 - 6848 / 21 * x  # d/d ln x of psi_5 (1 + 3 ln x) and of psi_6's -6848/21 ln x
    return (series + logs) / (256 * pi * eta * f)


def test_stationary_phase_time_by_autodiff_is_the_analytic_one():
    ev = js.SourceParams(**{**BNS, "tc": 0.0})
    f = jnp.geomspace(1.0, float(f_lso(ev)), 300)

    def h0_of(x):
        return amplitude(ev) * x ** (-7 / 6) * jnp.exp(1j * (pn_phase(ev.mc, ev.eta, x) - jnp.pi / 4))

    _, t = ap._dated(h0_of, ev, f, True)
    # Analytic against forward-mode derivative: both float64 sums of the same ~8 terms, the
    # largest (0PN, ~3e5 s at 1 Hz) cancelling nothing: agreement to ~1e-12 relative.
    np.testing.assert_allclose(t, _analytic_tf2_time(ev.mc, ev.eta, np.asarray(f)), rtol=1e-11)


def test_imr_time_is_the_post_newtonian_one_in_the_inspiral():
    # IMRPhenomD's inspiral is TaylorF2 3.5PN plus calibrated higher-order terms and a
    # peak-aligned t_c; below 10 Hz a BNS is far from merger (x ~ 0.05), where those add
    # ~1e-4 of the time to merger. The offset of t_c (peak against 2 f_LSO, ~ms) is removed.
    ev = js.SourceParams(**{**BNS, "tc": 0.0, "eta": 0.24})
    f = jnp.geomspace(1.0, 10.0, 50)
    f_cut = ap._cut(0.2)(ev)

    def h0_of(x):
        return jnp.conj(ap._with_exact_cut(lambda y: ap._aligned_spin(ap._D)(ev, y), f_cut, x))

    _, t = ap._dated(h0_of, ev, f, True)
    t_pn = _analytic_tf2_time(ev.mc, ev.eta, np.asarray(f))
    offset = float(t[-1] - t_pn[-1])
    assert abs(offset) < 0.05
    np.testing.assert_allclose(np.asarray(t) - offset, t_pn, rtol=2e-4)
    assert np.all(np.diff(np.asarray(t)) > 0)  # later at higher f


DENSE = 50_001


def _dense_snr(ev, net, n=DENSE):
    """Network SNR by the trapezoid rule on n geometric nodes per detector (no product
    grid, no shared nodes: an independent quadrature of the same integrand)."""
    model = ap.approximant(net.waveform)
    total = 0.0
    for det in net.detectors:
        hi = min(float(model.f_upper(ev)), float(np.exp(det.noise.log_f[-1])))
        f = jnp.geomspace(max(net.f_lower, float(np.exp(det.noise.log_f[0]))), hi, n)
        h = ap.waveform_strain(ev, det, f, net.waveform)
        y = np.asarray(jnp.abs(h) ** 2 * inverse_asd(det.noise, f) ** 2)
        total += 4.0 * np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(np.asarray(f))) / det.noise_scale**2
    return float(np.sqrt(total))


@pytest.mark.parametrize(
    "waveform, params",
    [
        ("IMRPhenomD_NRTidalv2", {**BNS, "lambda1": 400.0, "lambda2": 450.0}),
        ("IMRPhenomD", {**BBH, "mc": 26.1 * 1.1, "dl": 500.0}),  # 30+30 Msun at z ~ 0.1
    ],
)
def test_imr_snr_converged_on_the_default_grid(waveform, params):
    ev = js.SourceParams(**params)
    # One detector of each noise curve (ET-D, CE), each on its own product grid.
    net = js.network((js.et_triangle()[0], js.cosmic_explorer("USA")), waveform=waveform)
    # The 1e-4. The default 201-node product grid gives ~1e-6 here (trapezoid error
    # of the dense reference on 5e4 nodes: ~1e-8).
    assert float(js.snr(ev, net)) == pytest.approx(_dense_snr(ev, net), rel=1e-4)


def _strain_jacobian(wrt, waveform):
    # From 20 Hz: below, the phase moves by ~1e10 rad per unit eta, too fast for a central
    # difference in float64 (the derivative itself is exact at any f).
    net = js.network(js.et_triangle()[:1], waveform=waveform, n_freq=61, f_lower=20.0)

    def strains(x, ev):
        return js.whitened_strain(js.gw.fisher.with_parameters(ev, wrt, x), net)

    return jax.jit(strains), jax.jit(jax.jacfwd(strains)), np.exp(np.asarray(net.grids.u_nodes[0]))


def test_spin_and_tide_derivatives_match_central_differences():
    ev = js.SourceParams(**{**BNS, "chi1": 0.02, "chi2": 0.01, "lambda1": 400.0, "lambda2": 450.0})
    wrt = ("chi1", "chi2", "lambda1", "lambda2", "eta")
    strains, jac, f = _strain_jacobian(wrt, "IMRPhenomD_NRTidalv2")
    x0 = js.gw.fisher.parameter_values(ev, wrt)
    j = np.asarray(jac(x0, ev))
    # Fourth-order central differences, error (a dx)^4/30 for e^{i a x}, a = dPhi/dx at
    # 20 Hz: ~1e3 rad per unit spin, ~1e-2 per unit Lambda, ~1e7 per unit eta. Steps 1e-5,
    # 1e-1 and 3e-9 make it < 1e-8. Rounding: ripple's phase carries ~1e-7 rad absolute
    # (it subtracts large reference terms), over the step ~1e-5 of the eta column, less for
    # the others (measured: 4e-6). Tolerance 3e-5 of each column's largest entry: above
    # both, far below what a wrong derivative (a dropped term, a stopped gradient) gives.
    for i, step in enumerate((1e-5, 1e-5, 1e-1, 1e-1, 3e-9)):
        dx = np.zeros(len(wrt))
        dx[i] = step
        at = [np.asarray(strains(x0 + k * dx, ev)) for k in (-2, -1, 1, 2)]
        fd = (at[0] - 8 * at[1] + 8 * at[2] - at[3]) / (12 * step)
        scale = np.abs(j[..., i]).max()
        assert scale > 0
        np.testing.assert_allclose(j[..., i], fd, atol=3e-5 * scale, rtol=0)
    # eta = 1/4 exactly: ripple's sqrt(1 - 4 eta) has an infinite derivative there
    # (ap.ETA_SHRINK). The Jacobian is finite. Below the merger frequency its eta column is
    # the limit from below: with equal spins and tides, IMRPhenomD and the tidal phase read
    # delta = sqrt(1 - 4 eta) through delta^2 alone, so at eta = 1/4 - 1e-8 (delta = 2e-4)
    # the column differs by O(delta) ~ 2e-4; tolerance 2e-3. (Above ~1.5 kHz the taper's
    # merger frequency, a fit in q = 1 + 2 delta + ..., makes d h/d eta diverge as 1/delta
    # in the model itself: see ap.ETA_SHRINK.)
    twins = {**BNS, "chi1": 0.02, "chi2": 0.02, "lambda1": 400.0, "lambda2": 400.0}
    columns = []
    for eta in (0.25, 0.25 - 1e-8):
        ev = js.SourceParams(**{**twins, "eta": eta})
        columns.append(np.asarray(jac(js.gw.fisher.parameter_values(ev, wrt), ev))[..., 4])
    assert np.all(np.isfinite(columns[0]))
    before = f < 1000.0
    np.testing.assert_allclose(
        columns[0][..., before], columns[1][..., before], atol=2e-3 * np.abs(columns[1]).max(), rtol=0
    )


def test_nrtidalv2_without_tides_is_phenom_d_before_merger():
    # NRTidalv2 = IMRPhenomD x tidal amplitude x e^{i tidal phase} x a Planck taper from the
    # merger frequency (Dietrich et al. 2019, Eq. 25); at Lambda = 0 the tidal parts vanish,
    # so below the taper's start (f_merger ~ 1.9 kHz here) the two are one waveform.
    ev = js.SourceParams(**{**BNS, "eta": 0.24})
    det = js.et_triangle()[0]
    f = jnp.geomspace(2.0, 500.0, DENSE)  # the dense test's shape: its programs serve here
    d = ap.waveform_strain(ev, det, f, "IMRPhenomD")
    t = ap.waveform_strain(ev, det, f, "IMRPhenomD_NRTidalv2")
    np.testing.assert_allclose(t, d, rtol=1e-9, atol=0)


def test_taylor_f2_by_name_is_the_paper_waveform():
    ev = js.SourceParams(**BNS)
    det = js.et_triangle()[1]
    f = jnp.geomspace(1.0, 1000.0, 64)
    np.testing.assert_array_equal(ap.waveform_strain(ev, det, f, "TaylorF2"), js.strain(ev, det, f))


def test_bad_waveform_inputs_name_the_field():
    with pytest.raises(ValueError, match=r"unknown waveform 'PhenomZ'.*IMRPhenomD_NRTidalv2"):
        js.network("ET", waveform="PhenomZ")
    with pytest.raises(ValueError, match=r"chi1 must lie in \[-1.0, 1.0\]"):
        js.snr(js.SourceParams(**{**BNS, "chi1": 1.2}), js.network("ET", waveform="IMRPhenomD"))
    with pytest.raises(ValueError, match=r"lambda2 must lie in \[0.0, inf\)"):
        js.SourceParams(**{**BNS, "lambda2": -1.0}).validate()
    with pytest.raises(ValueError, match=r"'TaylorF2' does not depend on \['chi1'\].*IMRPhenomD"):
        fisher_matrix(js.SourceParams(**BNS), js.network("ET"), ("dl", "chi1"))
    with pytest.raises(ValueError, match=r"does not depend on \['lambda1'\]"):
        fisher_matrix(js.SourceParams(**BNS), js.network("ET", waveform="IMRPhenomD"), ("lambda1",))


def test_tidal_time_has_finite_derivatives_at_the_taper():
    # A BNS at z ~ 4 whose merger frequency (398.80 Hz, ripple's NRTidalv2) lies just below a
    # frequency node: there ripple's Planck taper has a derivative whose own derivative is
    # NaN, which the Fisher matrix of t(f) would need; t(f) comes from the untapered phase.
    ev = js.SourceParams(**{**BNS, "mc": 5.86520129274424, "eta": 0.249867878156573, "dl": 34303.48,
                            "chi1": 0.01, "chi2": 0.02, "lambda1": 400.0, "lambda2": 400.0})  # fmt: skip
    source = ap.approximant("IMRPhenomD_NRTidalv2").source
    f = jnp.array([20.0, 398.80, 398.93226479, 399.5, 450.0])

    def t_of(mc, lam):
        return source(js.SourceParams(**{**vars(ev), "mc": mc, "lambda1": lam}), f, True).t

    jac = jax.jit(jax.jacfwd(t_of, argnums=(0, 1)))(ev.mc, ev.lambda1)
    assert all(np.all(np.isfinite(np.asarray(j))) for j in jac)
