import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import integrate

import jaxsiren as js
from jaxsiren._compile import jit
from jaxsiren.gw.psd import (
    inverse_asd,
    log_psd,
    noise_curve_from_table,
    product_grid,
    product_weights,
    psd,
    resources,
)


def test_builtin_curves_match_the_shipped_tables():
    et = js.noise_curve("ET-D")
    ce = js.noise_curve("CE2-40-CBO")
    assert et.log_f.size == 3000 and ce.log_f.size == 1000
    assert et.f_min == pytest.approx(1.0) and et.f_max == pytest.approx(1e4)
    assert ce.f_min == pytest.approx(3.0) and ce.f_max == pytest.approx(7000.0)
    # At the knots, S_n = ASD^2 exactly (PROVENANCE.md: the files are ASDs).
    f0, a0 = np.exp(et.log_f[100]), 3.5e-17
    f_tab, asd_tab = np.loadtxt(resources.files("jaxsiren") / "data/psd/et_d_asd.txt").T
    np.testing.assert_allclose(psd(et, f_tab[::97]), asd_tab[::97] ** 2, rtol=1e-12)
    assert f0 > 0 and a0 > 0


def test_log_log_interpolation_and_blind_outside():
    curve = noise_curve_from_table("toy", [1.0, 10.0, 100.0], [1e-20, 1e-22, 1e-23], kind="asd")
    # Halfway in ln f between knots, ln S is halfway too.
    np.testing.assert_allclose(psd(curve, np.sqrt(10.0)), 1e-40 * np.sqrt(1e-4), rtol=1e-12)
    assert np.isinf(psd(curve, 0.5)) and np.isinf(psd(curve, 200.0))
    assert float(inverse_asd(curve, 0.5)) == 0.0 and float(inverse_asd(curve, 200.0)) == 0.0


def test_asd_and_psd_files_agree(tmp_path):
    f = np.geomspace(2, 2000, 50)
    a = 1e-23 * (1 + (20 / f) ** 4)
    np.savetxt(tmp_path / "asd.txt", np.column_stack([f, a]))
    np.savetxt(tmp_path / "psd.csv", np.column_stack([f, a**2]), delimiter=",", header="f,psd")
    c1 = js.load_noise_curve(tmp_path / "asd.txt", kind="asd")
    c2 = js.load_noise_curve(tmp_path / "psd.csv", kind="psd")
    np.testing.assert_allclose(c1.log_psd, c2.log_psd, rtol=1e-13)
    assert c1.name == "asd"


@pytest.mark.parametrize(
    "body, message",
    [
        ("1 2 3\n", "line 1: expected 2 columns"),
        ("1 1e-23\n2 abc\n", "line 2: not a number"),
        ("1 1e-23\n2 -1e-23\n", "line 2: noise must be finite and > 0"),
        ("1 1e-23\n0 1e-23\n", "line 2: frequency must be finite and > 0"),
        ("# header\n1 1e-23\n3 1e-23\n2 1e-23\n", "line 4: frequencies must increase"),
        ("1 1e-23\n", "at least 2 rows"),
    ],
)
def test_malformed_files_name_file_and_line(tmp_path, body, message):
    path = tmp_path / "bad.txt"
    path.write_text(body)
    with pytest.raises(ValueError, match=message) as info:
        js.load_noise_curve(path)
    assert "bad.txt" in str(info.value)


def test_unknown_curve_and_kind():
    with pytest.raises(ValueError, match="unknown noise curve"):
        js.noise_curve("LIGO-O5")
    with pytest.raises(ValueError, match="kind"):
        noise_curve_from_table("x", [1, 2], [1, 1], kind="amplitude")


@pytest.fixture(scope="module")
def et_grid():
    return product_grid(js.noise_curve("ET-D"), 0.0, np.log(4096.0), 201)


def _reference(curve, g, u_cut):
    """∫_0^u_cut g(u) W(u) du by scipy quad, split at every table knot (W has kinks there)."""
    knots = curve.log_f[(curve.log_f > 0) & (curve.log_f < u_cut)]
    edges = np.concatenate([[0.0], knots, [u_cut]])

    def integrand(u):
        return g(u) * np.exp(-(4 / 3) * u - np.interp(u, curve.log_f, curve.log_psd))

    return sum(
        integrate.quad(integrand, a, b, epsrel=1e-12)[0] for a, b in zip(edges[:-1], edges[1:], strict=True)
    )


# Smooth-part tolerance for g = cos(3u) + 2 on h = 0.0416: quadratic panels err by about
# h^4 max|g4|/180 / min(g) = 1.7e-6 (g4 the fourth derivative), so 1e-5. The cut panel is
# linear (h^2 g2/12 on one panel): harmless at BNS cut-offs (2 f_LSO >= 143 Hz), but a cut
# on ET-D's steep low-frequency wall puts much of the weight in that panel, hence 1e-4.
@pytest.mark.parametrize("f_cut, rtol", [(11.7, 1e-4), (143.0, 1e-5), (420.2, 1e-5), (1570.0, 1e-5)])
def test_product_weights_are_exact_for_the_table(et_grid, f_cut, rtol):
    curve = js.noise_curve("ET-D")
    u_cut = np.log(f_cut)
    w = np.asarray(product_weights(et_grid, u_cut))
    # g = 1: the weights integrate the tabulated W exactly (the 1e-11 covers the quad).
    ref = _reference(curve, lambda u: 1.0, u_cut)
    assert w.sum() == pytest.approx(ref, rel=1e-11)
    # A smooth g (the rest of an integrand) is integrated to the interpolation error:
    # quadratic panels (h^4) plus one linear panel at the cut (h^2 on one panel).
    g = lambda u: np.cos(3 * u) + 2.0  # noqa: E731
    ref_g = _reference(curve, g, u_cut)
    assert np.sum(w * g(et_grid.u_nodes)) == pytest.approx(ref_g, rel=rtol)


@pytest.mark.parametrize("name, n", [("ET-D", 51), ("ET-D", 201), ("ET-D", 1601), ("CE2-40-CBO", 201)])
def test_weights_are_nonnegative(name, n):
    # Negative weights would make sqrt(weight) h undefined; steep panels fall back to linear.
    grid = product_grid(js.noise_curve(name), 0.0, np.log(4096.0), n)
    cuts = jnp.linspace(np.log(3.0), np.log(5000.0), 400)
    ws = jit(jax.vmap(lambda u: product_weights(grid, u)))(cuts)
    assert float(ws.min()) >= 0.0


def test_log_psd_outside_is_inf():
    assert np.isinf(log_psd(js.noise_curve("CE2-40-CBO"), 2.9))
