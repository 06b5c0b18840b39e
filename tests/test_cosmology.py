import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import integrate

import jaxsiren as js
from jaxsiren.constants import C_KM_S, HUBBLE_TIME_GYR_KM_S_MPC

Z = np.array([1e-4, 1e-3, 0.01, 0.1, 0.5, 1.0, 2.0, 3.5, 5.0, 10.0, 15.0, 20.0])
H0, OM = 67.8, 0.308


def inv_e(z, om=OM):
    return 1.0 / np.sqrt(om * (1 + z) ** 3 + 1 - om)


def quad(f, a, b):
    return integrate.quad(f, a, b, epsabs=0.0, epsrel=1e-13, limit=200)[0]


@pytest.fixture(scope="module")
def reference():
    dc = np.array([C_KM_S / H0 * quad(inv_e, 0, z) for z in Z])
    th = HUBBLE_TIME_GYR_KM_S_MPC / H0
    lookback = np.array([th * quad(lambda x: inv_e(x) / (1 + x), 0, z) for z in Z])
    age = np.array([th * quad(lambda x: inv_e(x) / (1 + x), z, np.inf) for z in Z])
    return dc, lookback, age


# The issue asks for <= 1e-9 relative against scipy quad on z in [1e-4, 20]; quad itself is
# converged to ~1e-13, and 32-node Gauss-Legendre in ln(1+z) reaches ~1e-15.
RTOL = 1e-9


def test_distances_against_quad(cosmo, reference):
    dc, _, _ = reference
    np.testing.assert_allclose(js.comoving_distance(cosmo, Z), dc, rtol=RTOL)
    np.testing.assert_allclose(js.luminosity_distance(cosmo, Z), (1 + Z) * dc, rtol=RTOL)
    dvdz = 4 * np.pi * C_KM_S / H0 * dc**2 * inv_e(Z)
    np.testing.assert_allclose(js.differential_comoving_volume(cosmo, Z), dvdz, rtol=RTOL)


def test_times_against_quad_and_closed_form(cosmo, reference):
    _, lookback, age = reference
    np.testing.assert_allclose(js.lookback_time(cosmo, Z), lookback, rtol=RTOL)
    np.testing.assert_allclose(js.cosmic_time(cosmo, Z), age, rtol=RTOL)
    # Flat LCDM closed form: t = 2 t_H/(3 sqrt(OL)) asinh(sqrt(OL/Om) (1+z)^-1.5).
    ol = 1 - OM
    closed = (
        2 * HUBBLE_TIME_GYR_KM_S_MPC / H0 / (3 * np.sqrt(ol)) * np.arcsinh(np.sqrt(ol / OM) * (1 + Z) ** -1.5)
    )
    np.testing.assert_allclose(js.cosmic_time(cosmo, Z), closed, rtol=1e-12)
    # physics_facts.md 2.2: age 13.8018 Gyr, t_H = 14.4217 Gyr for (67.8, 0.308).
    assert abs(float(js.age(cosmo)) - 13.8018) < 1e-4
    assert abs(float(js.cosmology.hubble_time(cosmo)) - 14.4217) < 1e-4


def test_published_values(cosmo):
    # physics_facts.md 2.3 (computed independently there): d_L(1), d_L(2), H(1).
    np.testing.assert_allclose(js.luminosity_distance(cosmo, [1.0, 2.0]), [6789.983, 15935.089], atol=1e-3)
    np.testing.assert_allclose(js.hubble_parameter(cosmo, 1.0), 120.4476, atol=1e-4)


def test_einstein_de_sitter_limit():
    eds = js.FlatLambdaCDM(H0=70.0, Om=1.0)
    z = jnp.array([0.1, 1.0, 5.0])
    exact = 2 * C_KM_S / 70.0 * (1 + z) * (1 - 1 / jnp.sqrt(1 + z))
    np.testing.assert_allclose(js.luminosity_distance(eds, z), exact, rtol=1e-13)


def test_inverse_time(cosmo):
    t = js.cosmic_time(cosmo, Z)
    np.testing.assert_allclose(js.redshift_at_time(cosmo, t), Z, rtol=1e-10)
    w = js.FlatW0WaCDM(H0=H0, Om=OM, w0=-0.9, wa=0.3)
    np.testing.assert_allclose(js.redshift_at_time(w, js.cosmic_time(w, Z)), Z, rtol=1e-10)
    assert js.redshift_at_time(cosmo, jnp.ones((2, 3))).shape == (2, 3)


def test_w0wa_reduces_to_lcdm(cosmo):
    w = js.FlatW0WaCDM(H0=H0, Om=OM, w0=-1.0, wa=0.0)
    np.testing.assert_allclose(js.luminosity_distance(w, Z), js.luminosity_distance(cosmo, Z), rtol=1e-14)


def test_gradients(cosmo):
    z = 1.3
    g = jax.grad(lambda c: js.luminosity_distance(c, z))(cosmo)
    dl = js.luminosity_distance(cosmo, z)
    # d_L is proportional to 1/H0: d d_L/d H0 = -d_L/H0 exactly.
    np.testing.assert_allclose(g.H0, -dl / H0, rtol=1e-12)
    # d/dOm against quad of the analytic integrand -(1/2)((1+z)^3 - 1)/E^3.
    dom = (1 + z) * C_KM_S / H0 * quad(lambda x: -0.5 * ((1 + x) ** 3 - 1) * inv_e(x) ** 3, 0, z)
    np.testing.assert_allclose(g.Om, dom, rtol=1e-9)
    # Shapes: jacfwd over an array of z.
    jac = jax.jacfwd(lambda c: js.luminosity_distance(c, Z))(cosmo)
    assert jac.Om.shape == Z.shape and np.all(np.isfinite(jac.Om))


def test_validate():
    with pytest.raises(ValueError, match="Om"):
        js.FlatLambdaCDM(H0=70.0, Om=1.5).validate()
    with pytest.raises(ValueError, match="H0"):
        js.FlatLambdaCDM(H0=-1.0, Om=0.3).validate()
    with pytest.raises(ValueError, match="t_gyr"):
        js.redshift_at_time(js.FlatLambdaCDM(H0=70.0, Om=0.3), -1.0)
