import math

import jax.numpy as jnp
import numpy as np
import pytest

import jaxsiren as js
from jaxsiren.constants import R_EARTH_S, SIDEREAL_DAY_S
from jaxsiren.gw.detectors import arm_vectors, polarization_axes, source_direction

ET = js.et_triangle()
CE = js.cosmic_explorer("USA")
CE_AUS = js.cosmic_explorer("AUS")


@pytest.fixture(scope="module")
def sky():
    # Quasi-Monte-Carlo-free: a deterministic isotropic grid in (cos theta, phi, psi).
    n = 64
    cos_t = (np.arange(n) + 0.5) / n * 2 - 1
    phi = (np.arange(n) + 0.5) / n * 2 * np.pi
    psi = (np.arange(16) + 0.5) / 16 * np.pi
    c, p, s = np.meshgrid(cos_t, phi, psi, indexing="ij")
    return np.arccos(c).ravel(), p.ravel(), s.ravel()


@pytest.mark.parametrize("det", [ET[0], ET[2], CE, CE_AUS], ids=lambda d: d.name)
def test_sky_average(det, sky):
    # <F+^2 + Fx^2> over the sphere and psi is (2/5) sin^2(zeta) (e.g. Maggiore, GW vol. 1,
    # 7.2). The midpoint grid integrates the degree-4 angular polynomial to ~1e-4.
    fp, fc = js.antenna_pattern(det, *sky, 1234.5)
    assert float(jnp.mean(fp**2 + fc**2)) == pytest.approx(0.4 * math.sin(det.zeta) ** 2, rel=1e-3)


def test_et_null_stream(sky):
    # The three ET interferometers (arms rotated by 2pi/3) have patterns summing to zero.
    fp = sum(js.antenna_pattern(d, *sky, 500.0)[0] for d in ET)
    fc = sum(js.antenna_pattern(d, *sky, 500.0)[1] for d in ET)
    assert float(jnp.max(jnp.abs(fp))) < 1e-14 and float(jnp.max(jnp.abs(fc))) < 1e-14


def test_polarization_symmetries(sky):
    th, ph, ps = sky
    f0 = js.antenna_pattern(CE, th, ph, ps, 0.0)
    f_pi = js.antenna_pattern(CE, th, ph, ps + np.pi, 0.0)
    f_half = js.antenna_pattern(CE, th, ph, ps + np.pi / 2, 0.0)
    for a, b, c in zip(f0, f_pi, f_half, strict=True):
        np.testing.assert_allclose(a, b, atol=1e-14)
        np.testing.assert_allclose(a, -c, atol=1e-14)
    x, y = polarization_axes(th, ph, ps)
    n = source_direction(th, ph)
    # X, Y, n orthonormal.
    for u, v in ((x, y), (x, n), (y, n)):
        np.testing.assert_allclose(np.sum(u * v, -1), 0.0, atol=1e-14)
    np.testing.assert_allclose(np.linalg.norm(y, axis=-1), 1.0, rtol=1e-14)


@pytest.mark.parametrize("det", [ET[1], CE, CE_AUS], ids=lambda d: d.name)
@pytest.mark.parametrize("t", [0.0, 3.7e4])
def test_zenith_source_closed_form(det, t):
    # Overhead source: X at angle alpha from arm l in the detector plane gives
    # F+ = [cos 2a - cos 2(a - zeta)]/2, |Fx| = |sin 2a - sin 2(a - zeta)|/2, so that
    # F+^2 + Fx^2 = sin^2 zeta for any psi.
    e_r = js.position(det, t) / R_EARTH_S
    theta, phi = float(np.arccos(e_r[2])), float(np.arctan2(e_r[1], e_r[0]))
    for psi in (0.0, 0.4, 1.3):
        fp, fc = js.antenna_pattern(det, theta, phi, psi, t)
        x_ax, _ = polarization_axes(jnp.asarray(theta), jnp.asarray(phi), jnp.asarray(psi))
        l_arm, m_arm = arm_vectors(det, t)
        a = np.arctan2(np.dot(np.cross(l_arm, x_ax), e_r), np.dot(l_arm, x_ax))
        assert float(fp) == pytest.approx(0.5 * (np.cos(2 * a) - np.cos(2 * (a - det.zeta))), abs=1e-13)
        assert abs(float(fc)) == pytest.approx(
            abs(0.5 * (np.sin(2 * a) - np.sin(2 * (a - det.zeta)))), abs=1e-13
        )
        assert float(fp**2 + fc**2) == pytest.approx(math.sin(det.zeta) ** 2, abs=1e-13)


@pytest.mark.parametrize("det", [ET[1], CE_AUS], ids=lambda d: d.name)
def test_patterns_are_the_tensor_contractions(det):
    # antenna_pattern (arm projections l.X, m.Y, ...) against the 3x3 detector tensor's
    # contractions D : (XX - YY) and D : (XY + YX), for one source direction at 97 times
    # over a sidereal day and 64 directions at one time. Entries are O(1), so 1e-15 is a
    # few ulp.
    t = np.linspace(0.0, SIDEREAL_DAY_S, 97)
    th, ph, ps = np.linspace(0.1, 3.0, 64), np.linspace(0.0, 6.2, 64), np.linspace(0.0, 3.1, 64)
    for theta, phi, psi, times in ((th[5], ph[40], ps[9], t), (th, ph, ps, 3.7e4)):
        fp, fx = js.antenna_pattern(det, theta, phi, psi, times)
        x, y = polarization_axes(*(jnp.asarray(a, dtype=float) for a in (theta, phi, psi)))
        d = np.asarray(js.detector_tensor(det, times))
        e_plus = np.einsum("...i,...j->...ij", x, x) - np.einsum("...i,...j->...ij", y, y)
        e_cross = np.einsum("...i,...j->...ij", x, y) + np.einsum("...i,...j->...ij", y, x)
        np.testing.assert_allclose(fp, np.sum(d * e_plus, axis=(-2, -1)), rtol=0, atol=1e-15)
        np.testing.assert_allclose(fx, np.sum(d * e_cross, axis=(-2, -1)), rtol=0, atol=1e-15)


def test_pole_detector_textbook_pattern(sky):
    # L detector at the north pole, arms along x and y: F+^2 + Fx^2 =
    # [(1+cos^2 t)/2 cos 2p]^2 + [cos t sin 2p]^2 (Thorne 1987, psi-independent form).
    det = js.Detector("pole", 0.0, math.pi / 2, -math.pi / 2, math.pi / 2, js.noise_curve("CE2-40-CBO"))
    l_arm, m_arm = arm_vectors(det, 0.0)
    np.testing.assert_allclose(l_arm, [1, 0, 0], atol=1e-15)
    np.testing.assert_allclose(m_arm, [0, 1, 0], atol=1e-15)
    th, ph, ps = sky
    fp, fc = js.antenna_pattern(det, th, ph, ps, 0.0)
    expect = (0.5 * (1 + np.cos(th) ** 2) * np.cos(2 * ph)) ** 2 + (np.cos(th) * np.sin(2 * ph)) ** 2
    np.testing.assert_allclose(fp**2 + fc**2, expect, atol=1e-14)


def test_tensor_position_and_rotation():
    d = js.detector_tensor(CE, jnp.array([0.0, 1e4]))
    assert d.shape == (2, 3, 3)
    np.testing.assert_allclose(d, np.swapaxes(d, -1, -2), atol=1e-16)
    np.testing.assert_allclose(np.trace(d, axis1=-2, axis2=-1), 0.0, atol=1e-15)
    # Full Earth turn: same tensor after one sidereal day; rotated about z in between.
    np.testing.assert_allclose(
        js.detector_tensor(CE, SIDEREAL_DAY_S), js.detector_tensor(CE, 0.0), atol=1e-12
    )
    r0, r6 = js.position(CE, 0.0), js.position(CE, SIDEREAL_DAY_S / 4)
    assert float(jnp.linalg.norm(r0)) == pytest.approx(R_EARTH_S, rel=1e-14)
    np.testing.assert_allclose(r6[:2], [-r0[1], r0[0]], atol=1e-14)
    assert float(r6[2]) == pytest.approx(float(r0[2]), rel=1e-14)


def test_et_geometry_and_sites():
    assert [round(d.gamma - ET[0].gamma, 12) for d in ET] == [
        0.0,
        round(2 * math.pi / 3, 12),
        round(4 * math.pi / 3, 12),
    ]
    assert all(d.zeta == pytest.approx(math.pi / 3) for d in ET)
    # Paper Table 1 (rounded to 6 decimals there).
    assert ET[0].longitude == pytest.approx(0.183338, abs=1e-6)
    assert ET[0].latitude == pytest.approx(0.761512, abs=1e-6)
    assert ET[0].gamma == pytest.approx(2.802430, abs=1e-6)
    assert CE_AUS.gamma == pytest.approx(0.785398, abs=1e-6) and CE.zeta == pytest.approx(math.pi / 2)
    with pytest.raises(ValueError, match="site"):
        js.cosmic_explorer("EU")
