import dataclasses
import importlib
import itertools
import math
import subprocess
import sys

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import integrate

import jaxsiren as js
from jaxsiren._chunks import as_traced
from jaxsiren._compile import jit
from jaxsiren.constants import MPC_S, MSUN_S, SIDEREAL_DAY_S

network_module = importlib.import_module("jaxsiren.gw.network")
psd = importlib.import_module("jaxsiren.gw.psd")
waveform = importlib.import_module("jaxsiren.gw.waveform")


def pole_detector(curve):
    # Arms along x and y at the north pole; a source overhead with psi = 0 has F+ = -1, Fx = 0.
    return js.Detector("pole", 0.0, math.pi / 2, -math.pi / 2, math.pi / 2, js.noise_curve(curve))


def face_on(cosmo, z):
    mc = 2.8 * 0.25**0.6 * (1 + z)
    return js.SourceParams(
        mc=mc, eta=0.25, dl=js.luminosity_distance(cosmo, z), theta=0.0, phi=0.0, psi=0.0, v=1.0
    )


def snr_by_quad(curve, ev):
    """Paper Eq. 16 with Q = 2, by scipy quad on the log-log interpolated PSD, split at knots."""
    mc_s, dl_s = float(ev.mc) * MSUN_S, float(ev.dl) * MPC_S
    lo = max(1.0, curve.f_min)
    hi = min(float(js.f_lso(ev)), curve.f_max)
    knots = np.exp(curve.log_f)
    edges = np.concatenate([[lo], knots[(knots > lo) & (knots < hi)], [hi]])

    def integrand(f):
        return 4.0 * f ** (-7 / 3) / np.exp(np.interp(np.log(f), curve.log_f, curve.log_psd))

    total = sum(
        integrate.quad(integrand, a, b, epsrel=1e-12)[0] for a, b in zip(edges[:-1], edges[1:], strict=True)
    )
    return math.sqrt(5 * mc_s ** (5 / 3) / (24 * math.pi ** (4 / 3) * dl_s**2) * total)


@pytest.mark.parametrize(
    "curve, z, published",
    # physics_facts.md 6 (an independent 2e5-point trapezoid integration): rho for face-on,
    # F+ = 1, 1.4+1.4 Msun at z = 0.1 and 1.
    [("ET-D", 0.1, 117.15), ("ET-D", 1.0, 13.472), ("CE2-40-CBO", 0.1, 265.67), ("CE2-40-CBO", 1.0, 30.563)],
)
def test_snr_published_values_and_quad(cosmo, curve, z, published):
    ev = face_on(cosmo, z)
    net = js.network((pole_detector(curve),))
    rho = float(js.snr(ev, net, earth_rotation=False))
    # Stationary: the product rule integrates the tabulated PSD exactly; quad converges to 1e-12.
    assert rho == pytest.approx(snr_by_quad(net.detectors[0].noise, ev), rel=1e-10)
    # Published values are rounded to 5 significant digits.
    assert rho == pytest.approx(published, abs=0.6 * 10 ** (math.floor(math.log10(published)) - 4))


@pytest.fixture(scope="module")
def batch(cosmo):
    rng = np.random.default_rng(7)
    n = 12
    z = rng.uniform(0.01, 6.0, n)
    return js.SourceParams(
        mc=chirp(rng.normal(1.33, 0.09, n), rng.normal(1.33, 0.09, n)) * (1 + z),
        eta=jnp.full(n, 0.2499),
        dl=js.luminosity_distance(cosmo, z),
        theta=np.arccos(rng.uniform(-1, 1, n)),
        phi=rng.uniform(0, 2 * np.pi, n),
        psi=rng.uniform(0, np.pi, n),
        v=rng.uniform(0.7, 1.0, n),
        tc=rng.uniform(0, SIDEREAL_DAY_S, n),
        phic=rng.uniform(0, 2 * np.pi, n),
    )


def chirp(m1, m2):
    return (m1 * m2) ** 0.6 / (m1 + m2) ** 0.2


def test_rotating_snr_against_a_dense_reference(batch):
    # The default grid (201 nodes) against 10^5-node Simpson with the Earth turning: the
    # issue asks for <= 1e-4; the convergence study finds ~1e-5 at worst.
    ref = js.snr(batch, js.network("ET+CE", n_freq=100_001, rule="simpson"), per_detector=True, chunk_size=4)
    rho = js.snr(batch, js.network("ET+CE"), per_detector=True)
    assert float(jnp.max(jnp.abs(rho / ref - 1))) < 1e-4


def test_network_snr_is_quadrature_sum_and_structure(batch, net_etce):
    per = js.snr(batch, net_etce, per_detector=True)
    tot = js.snr(batch, net_etce)
    assert per.shape == (12, 5) and tot.shape == (12,)
    np.testing.assert_allclose(tot, jnp.sqrt(jnp.sum(per**2, -1)), rtol=1e-14)
    # Chunked equals unchunked; a 2-D batch keeps its shape; one event equals its row.
    np.testing.assert_allclose(js.snr(batch, net_etce, chunk_size=5), tot, rtol=1e-14)
    grid = jax.tree.map(lambda x: jnp.reshape(x, (3, 4)), batch)
    np.testing.assert_allclose(js.snr(grid, net_etce), tot.reshape(3, 4), rtol=1e-14)
    one = jax.tree.map(lambda x: x[5], batch)
    assert float(js.snr(one, net_etce)) == pytest.approx(float(tot[5]), rel=1e-13)
    # rho scales as 1/d_L exactly.
    far = js.SourceParams(**{**vars(one), "dl": 2 * one.dl})
    assert float(js.snr(far, net_etce)) == pytest.approx(float(tot[5]) / 2, rel=1e-13)


def test_earth_rotation_flag(batch, net_et):
    # With the Earth held still, the ET triangle's three SNRs obey sum_I F_I^2 symmetry:
    # rho^2 summed over ET is invariant under a rotation of the source about the vertical?
    # Simpler and exact: rotation off equals rotation on for a source that lasts ~0 s, i.e.
    # the flag only changes the pattern time. Check rotating and not differ, and agree
    # when t_c moves by a sidereal day (periodicity).
    on = js.snr(batch, net_et)
    off = js.snr(batch, net_et, earth_rotation=False)
    assert float(jnp.max(jnp.abs(on / off - 1))) > 1e-4
    later = js.SourceParams(**{**vars(batch), "tc": batch.tc + SIDEREAL_DAY_S})
    np.testing.assert_allclose(js.snr(later, net_et), on, rtol=1e-9)


def test_errors_and_guards(net_et):
    with pytest.raises(ValueError, match="unknown network"):
        js.network("LIGO")
    with pytest.raises(ValueError, match="v = cos"):
        js.snr(js.SourceParams(mc=1.2, eta=0.25, dl=100.0, theta=0.0, phi=0.0, psi=0.0, v=1.5), net_et)
    with pytest.raises(ValueError, match="n_freq"):
        js.network("ET", n_freq=200)
    with pytest.raises(ValueError, match="rule"):
        js.network("ET", rule="midpoint")


def test_float64_guard_names_the_line():
    code = "import jaxsiren as js; js.snr(js.SourceParams(1.2, .25, 100., 0., 0., 0., 1.), js.network('ET'))"
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env={"JAX_PLATFORMS": "cpu", "PATH": ""}
    )
    assert out.returncode != 0
    assert 'jax.config.update("jax_enable_x64", True)' in out.stderr


def test_named_networks(net_et, net_etce):
    assert net_et.n_det == 3 and net_etce.n_det == 5
    assert [d.name for d in net_etce.detectors] == ["ET1", "ET2", "ET3", "CE-USA", "CE-AUS"]
    # One grid per noise curve, stacked; ET's three interferometers share the first.
    assert net_etce.grids.u_nodes.shape == (2, net_etce.n_freq)
    assert net_etce.grid_of == (0, 0, 0, 1, 1) and net_et.grid_of == (0, 0, 0)
    assert network_module.DEFAULT_N_FREQ == net_et.n_freq


def test_stacked_detectors_equal_one_by_one(net_etce, cosmo):
    # whitened_strain reads each detector's grid from the stacked (for CE's shorter table,
    # padded) grids, and with vmap_detectors runs the five detectors as one vmap. Against
    # each detector's own unpadded grid, integrated one detector at a time, the arithmetic
    # is the same up to evaluation order: moduli agree to 1e-13 of the largest; the phases
    # (up to ~1e7 rad at a few Hz, whose float64 spacing is ~2e-9 rad) to ~1e-8, so the
    # complex values are compared at 1e-7. The cut points cover whole, partial and empty
    # panels.
    z = np.array([0.05, 0.6, 3.0])
    ev = js.SourceParams(
        mc=1.2 * (1 + z),
        eta=0.24,
        dl=np.asarray(js.luminosity_distance(cosmo, z)),
        theta=1.1,
        phi=0.4,
        psi=2.0,
        v=0.7,
        tc=5000.0,
    )
    # Compiled (one program per variant and noise curve), not ~160 eager operations.
    strains = jit(network_module.whitened_strain)

    @eqx.filter_jit
    def reference(one, det, grid):
        f = jnp.exp(grid.u_nodes)
        omega = psd.product_weights(grid, jnp.log(js.f_lso(one)))
        return 2.0 * f ** (7 / 6) * jnp.sqrt(omega) * waveform.strain(one, det, f)

    for i in range(3):
        one = jax.tree.map(lambda x, i=i: jnp.broadcast_to(x, z.shape)[i], ev)
        hws = [strains(one, net_etce, vmap_detectors=b) for b in (False, True)]
        for (k, det), hw in itertools.product(enumerate(net_etce.detectors), hws):
            grid = psd.product_grid(det.noise, np.log(net_etce.f_lower), np.log(4096.0), net_etce.n_freq)
            # The angles as inputs and the (static) name dropped: one program per noise curve.
            ref = reference(one, as_traced(dataclasses.replace(det, name="")), grid)
            scale = float(jnp.max(jnp.abs(ref)))
            np.testing.assert_allclose(jnp.abs(hw[k]), jnp.abs(ref), rtol=0, atol=1e-13 * scale)
            np.testing.assert_allclose(hw[k], ref, rtol=0, atol=1e-7 * scale)


def test_f_low_is_a_differentiable_lower_limit(cosmo):
    # The inner products start at f_low inside a grid laid from f_lower. Against a grid laid
    # from f_low itself (exact to 1e-9 here against 4001 nodes) the error is 6e-5 at 201
    # nodes and 3.6e-5 at 401: the panel holding f_low mixes quadratic and linear weights,
    # first order in the node spacing, inside the 1e-4 SNR budget (benchmarks/README.md).
    # Its derivative matches central differences.
    ev = js.SourceParams(mc=1.2 * 1.5, eta=0.249, dl=js.luminosity_distance(cosmo, 0.5), theta=1.0, phi=2.0,
                         psi=0.3, v=0.9, tc=500.0)  # fmt: skip
    base = js.network("ET+CE")
    moved = eqx.tree_at(lambda n: n.f_low, base, 5.0)
    exact = js.network("ET+CE", f_lower=5.0)
    rho = float(js.snr(ev, moved))
    assert rho < float(js.snr(ev, base))
    assert rho == pytest.approx(float(js.snr(ev, exact)), rel=1e-4)

    def rho_of(f_low):
        return js.snr(ev, eqx.tree_at(lambda n: n.f_low, base, f_low))

    grad = float(jit(jax.grad(rho_of))(np.asarray(5.0)))  # one program, not ~100 eager operations
    # h = 1e-4 Hz: inside one grid cell (the weights are smooth there), round-off
    # eps rho / h ~ 1e-10 against a derivative ~1e-2.
    fd = (float(rho_of(5.0 + 1e-4)) - float(rho_of(5.0 - 1e-4))) / 2e-4
    assert grad < 0 and grad == pytest.approx(fd, rel=1e-5)
