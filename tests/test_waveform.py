import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxsiren as js
from jaxsiren._compile import jit
from jaxsiren.constants import MPC_S, MSUN_S, R_EARTH_S
from jaxsiren.gw.waveform import amplitude


def chirp_mass(m1, m2):
    return (m1 * m2) ** 0.6 / (m1 + m2) ** 0.2


@pytest.mark.parametrize(
    "m1, m2, f, phase",
    [
        # physics_facts.md 1.4: S&S/gwbench convention, checked there against ripple.
        (1.4, 1.4, 100.0, 772.3377384906883),
        (1.5, 1.2, 10.0, 41255.745640532),
        (1.5, 1.2, 100.0, 833.778945164),
    ],
)
def test_pn_phase_worked_values(m1, m2, f, phase):
    eta = m1 * m2 / (m1 + m2) ** 2
    # The worked values carry 12-16 significant digits.
    assert float(js.pn_phase(chirp_mass(m1, m2), eta, f)) == pytest.approx(phase, rel=1e-12)


def test_pn_phase_newtonian_limit():
    # At low frequency the 0PN term dominates: Phi -> 3/(128 eta x^5), x = (pi M f)^(1/3).
    mc, eta, f = chirp_mass(1.4, 1.4), 0.25, 1e-3
    x = (np.pi * 2.8 * MSUN_S * f) ** (1 / 3)
    assert float(js.pn_phase(mc, eta, f)) == pytest.approx(3 / (128 * eta * x**5), rel=1e-3)


def make_event(**kw):
    base = dict(mc=1.4, eta=0.24, dl=1000.0, theta=0.7, phi=1.9, psi=0.4, v=0.8, tc=1234.0, phic=0.3)
    return js.SourceParams(**{**base, **kw})


def test_amplitude_and_modulus_closed_form():
    ev = make_event()
    det = js.cosmic_explorer("USA")
    f = jnp.geomspace(5.0, 1000.0, 64)
    h = js.strain(ev, det, f, earth_rotation=True)
    t_f = ev.tc - js.time_to_merger(ev.mc, f)
    fp, fc = js.antenna_pattern(det, ev.theta, ev.phi, ev.psi, t_f)
    q = jnp.sqrt((1 + ev.v**2) ** 2 * fp**2 + 4 * ev.v**2 * fc**2)  # paper Eq. 10
    a = np.sqrt(5 * np.pi / 96) * np.pi ** (-7 / 6) * (ev.mc * MSUN_S) ** (5 / 6) / (ev.dl * MPC_S)
    np.testing.assert_allclose(jnp.abs(h), a * q * f ** (-7 / 6), rtol=1e-13)
    assert float(amplitude(ev)) == pytest.approx(a, rel=1e-14)


def test_phase_structure_stationary():
    # Without rotation, arg h = 2 pi f (tc - n.r) - pi/4 - 2 phic + Phi_PN - phi_(2,0), with
    # phi_(2,0) = atan2(-2 v Fx, (1 + v^2) F+) (the paper's Eq. 11 on the right branch).
    ev = make_event()
    det = js.et_triangle()[0]
    f = jnp.array([3.0, 30.0, 300.0])
    h = js.strain(ev, det, f, earth_rotation=False)
    fp, fc = js.antenna_pattern(det, ev.theta, ev.phi, ev.psi, ev.tc)
    nr = jnp.dot(js.gw.detectors.source_direction(ev.theta, ev.phi), js.position(det, ev.tc))
    phi20 = jnp.arctan2(-2 * ev.v * fc, (1 + ev.v**2) * fp)
    expect = 2 * np.pi * f * (ev.tc - nr) - np.pi / 4 - 2 * ev.phic + js.pn_phase(ev.mc, ev.eta, f) - phi20
    np.testing.assert_allclose(jnp.angle(h * jnp.exp(-1j * expect)), 0.0, atol=1e-7)


def test_location_term_is_an_arrival_time_shift():
    # A detector displaced towards the source sees the signal earlier (physics_facts.md
    # section 0): for a source at the detector's zenith the group delay of h, with the PN
    # part removed, is t_c - R/c.
    det = js.cosmic_explorer("USA")
    r = js.position(det, 0.0)
    n = r / jnp.linalg.norm(r)
    ev = make_event(theta=float(jnp.arccos(n[2])), phi=float(jnp.arctan2(n[1], n[0])), tc=0.0)
    f1, f2 = 100.0, 100.01
    h = js.strain(ev, det, jnp.array([f1, f2]), earth_rotation=False)
    dphi = float(jnp.angle(h[1] / h[0])) - float(
        js.pn_phase(ev.mc, ev.eta, f2) - js.pn_phase(ev.mc, ev.eta, f1)
    )
    arrival = np.angle(np.exp(1j * dphi)) / (2 * np.pi * (f2 - f1))
    assert arrival == pytest.approx(-R_EARTH_S, rel=1e-6)


def test_time_to_merger_values():
    # 1.21 Msun chirp mass: 2.18567 s at 100 Hz (GWFAST's Newtonian coefficient, physics_facts 1.5).
    assert float(js.time_to_merger(1.21, 100.0)) == pytest.approx(2.18567, rel=1e-4)
    assert float(
        js.f_lso(
            js.SourceParams(mc=chirp_mass(1.4, 1.4), eta=0.25, dl=1.0, theta=0.0, phi=0.0, psi=0.0, v=1.0)
        )
    ) == pytest.approx(1570.4, rel=1e-4)


def test_vmap_and_jit_match_eager():
    det = js.cosmic_explorer("AUS")
    f = jnp.geomspace(4.0, 800.0, 33)
    evs = js.SourceParams(
        *(
            jnp.linspace(a, b, 4)
            for a, b in [
                (1.2, 1.5),
                (0.2, 0.25),
                (500, 2e4),
                (0.1, 3),
                (0, 6),
                (0, 3),
                (-1, 1),
                (0, 9e4),
                (0, 6),
            ]
        )
    )
    batched = jit(jax.vmap(lambda e: js.strain(e, det, f)))(evs)
    for i in range(4):
        one = js.strain(jax.tree.map(lambda x, i=i: x[i], evs), det, f)
        # Phases reach 2 pi f tc ~ 5e8 rad here, whose float64 spacing is 6e-8 rad.
        np.testing.assert_allclose(batched[i], one, rtol=1e-7)


@pytest.mark.parametrize(
    "field, value, message",
    [
        ("v", 1.2, "v = cos"),
        ("eta", 0.3, "eta"),
        ("eta", 0.0, "eta"),
        ("mc", -1.0, "mc"),
        ("dl", 0.0, "dl"),
        ("theta", np.nan, "theta"),
    ],
)
def test_validate_names_parameter_and_range(field, value, message):
    with pytest.raises(ValueError, match=message) as info:
        make_event(**{field: value}).validate()
    assert "must lie in" in str(info.value)


def test_strain_is_envelope_times_phase_factor():
    # strain = strain_envelope * exp(i strain_phase), and the envelope ignores t_c's phase
    # ramp, phi_c, M_c's PN phase: moving phi_c leaves it unchanged. Same operations in
    # the same order, so equal to rounding (1e-13 of |h|).
    ev = js.SourceParams(mc=1.3, eta=0.245, dl=800.0, theta=0.9, phi=4.0, psi=1.1, v=-0.3, tc=2e4, phic=0.2)
    det = js.cosmic_explorer("AUS")
    f = jnp.geomspace(3.0, 1200.0, 25)
    h = js.strain(ev, det, f)
    env = js.strain_envelope(ev, det, f)
    np.testing.assert_allclose(env * jnp.exp(1j * js.strain_phase(ev, det, f)), h, rtol=1e-13)
    moved = js.SourceParams(**{**vars(ev), "phic": 1.7})
    np.testing.assert_allclose(js.strain_envelope(moved, det, f), env, rtol=1e-15)
