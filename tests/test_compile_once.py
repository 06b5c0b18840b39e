"""One compiled program per network structure: new batch sizes and new values of continuous
parameters (a detector's angle, a prior's sigma_v) reuse it (issue 14).

Compilations are counted by the `count_compiles` fixture (conftest.py), so eager helper
ops that compile behind the scenes count too. Inputs are numpy arrays, sliced on the
host, so the test itself compiles nothing.
"""

import equinox as eqx
import jax
import numpy as np
import pytest

import jaxsiren as js
from jaxsiren._chunks import as_traced


def take(pool, a, b):
    return jax.tree.map(lambda x: x[a:b], pool)


@pytest.fixture(scope="module")
def net_et_small():
    # A small grid keeps each compile short; the structure (3 detectors) is ET's.
    return js.network("ET", n_freq=41)


def test_one_compile_for_every_batch_size(pool, net_et_small, count_compiles):
    js.fisher_matrix(take(pool, 0, 1000), net_et_small)  # compile both chunk programs
    js.snr(take(pool, 0, 1000), net_et_small)
    with count_compiles() as n:
        out = {m: np.asarray(js.fisher_matrix(take(pool, 0, m), net_et_small)) for m in (1001, 1002, 2000)}
        rho = {m: np.asarray(js.snr(take(pool, 0, m), net_et_small)) for m in (1000, 1001, 1002, 2000)}
    assert n[0] == 0
    # An event's result does not depend on the batch it came in (bit for bit).
    np.testing.assert_array_equal(out[1001][:1000], out[2000][:1000])
    np.testing.assert_array_equal(
        out[1002][3:], np.asarray(js.fisher_matrix(take(pool, 3, 1002), net_et_small))
    )
    np.testing.assert_array_equal(rho[1000], rho[2000][:1000])


def test_one_compile_for_detector_angles_and_sigma_v(pool, net_et_small, count_compiles):
    ev = take(pool, 0, 500)
    fim = js.fisher_matrix(ev, net_et_small)
    js.snr(ev, net_et_small)  # compiled here, so the test does not depend on the order it runs in
    js.distance_error(fim, ev.dl, ev.v, js.FaceOnPrior(0.05))
    with count_compiles() as n:
        results = []
        for gamma in (0.1, 0.7, 1.3):  # a plain Python float set with tree_at
            rotated = eqx.tree_at(lambda nw: nw.detectors[0].gamma, net_et_small, gamma)
            results.append(np.asarray(js.fisher_matrix(ev, rotated)))
        for lat in (0.2, -0.4):
            moved = eqx.tree_at(lambda nw: nw.detectors[1].latitude, net_et_small, lat)
            js.snr(ev, moved)
        errs = [
            np.asarray(js.distance_error(fim, ev.dl, ev.v, js.FaceOnPrior(s)).sigma)
            for s in (0.1, 0.01, 0.003)
        ]
    assert n[0] == 0
    # The values did change: the program is reused with new inputs, not with stale ones.
    assert not np.allclose(results[0], results[1])
    assert errs[0].mean() > errs[1].mean() > errs[2].mean()


def test_small_batches_share_a_few_programs(pool, net_et_small, count_compiles):
    # Below chunk_size the chunk is the next power of two (>= 8): sizes 9..16 share one.
    js.snr(take(pool, 0, 9), net_et_small)
    with count_compiles() as n:
        for m in (10, 13, 16):
            js.snr(take(pool, 0, m), net_et_small)
    assert n[0] == 0


def test_cpu_compiler_options_change_no_number(pool, net_et_small, count_compiles):
    # jaxsiren compiles its programs with per-program CPU options (jaxsiren._compile): a
    # compile-time choice of XLA's code generator, which must not change a single bit of
    # the result against the same program compiled with XLA's defaults.
    import importlib

    compile_module = importlib.import_module("jaxsiren._compile")
    chunks_module = importlib.import_module("jaxsiren._chunks")
    network_module = importlib.import_module("jaxsiren.gw.network")
    fisher_module = importlib.import_module("jaxsiren.gw.fisher")
    if jax.default_backend() == "cpu":
        assert compile_module.compiler_options() == compile_module.CPU_COMPILER_OPTIONS
    # A full chunk: the library's own executables (those `snr` and `fisher_matrix` run, so
    # reading them back compiles nothing), against the programs compiled with XLA's defaults.
    ev = take(pool, 0, chunks_module.DEFAULT_CHUNK)
    js.snr(ev, net_et_small), js.fisher_matrix(ev, net_et_small)
    for program, shared in (
        (network_module._snr_chunk, (net_et_small, True)),
        (fisher_module._fisher_chunk, (net_et_small, fisher_module.PAPER_PARAMETERS, True, False)),
    ):
        shared = as_traced(shared)
        with count_compiles() as n:
            ours = chunks_module._jitted(program)(ev, shared)
        assert n[0] == 0
        plain = eqx.filter_jit(program)(ev, shared)
        np.testing.assert_array_equal(np.asarray(ours), np.asarray(plain))


def test_small_batches_agree_with_full_chunks(pool, net_et_small):
    # Batches under 256 events run other programs than full chunks (detectors as one vmap,
    # compiled without LLVM's optimisation passes, jaxsiren.gw.network and jaxsiren._compile):
    # the same arithmetic in another order, so the same numbers to rounding. 1e-12
    # relative leaves 10^3-10^4 ulps for sums over ~10^2 nodes and detectors.
    small = take(pool, 0, 16)
    big = take(pool, 0, 300)
    np.testing.assert_allclose(js.snr(small, net_et_small), js.snr(big, net_et_small)[:16], rtol=1e-12)
    wrt = ("dl", "v", "psi", "tc")
    f_small = np.asarray(js.fisher_matrix(small, net_et_small, wrt))
    f_big = np.asarray(js.fisher_matrix(big, net_et_small, wrt))[:16]
    scale = np.sqrt(np.einsum("nii,njj->nij", f_big, f_big))  # entries relative to sqrt(F_ii F_jj)
    np.testing.assert_allclose(f_small / scale, f_big / scale, rtol=0, atol=1e-12)


def test_compiled_programs_run_inside_a_callers_trace():
    # JAX refuses compile options on a nested jit: inside a user's jit or grad, jaxsiren's
    # `jit` must be plain filter_jit, with the same values and derivatives as outside.
    import importlib

    compile_module = importlib.import_module("jaxsiren._compile")
    f = compile_module.jit(lambda x: jax.numpy.sin(x) * x)
    x = 0.7
    assert float(jax.jit(f)(x)) == float(f(x))
    # d/dx (x sin x) = sin x + x cos x, exactly (no finite difference needed).
    np.testing.assert_allclose(float(jax.grad(f)(x)), np.sin(x) + x * np.cos(x), rtol=1e-15)


def test_catalog_observations_compile_once_for_every_size(pool, count_compiles):
    # A catalog's errors and mock distances run one block program, whatever its size:
    # after 3 events, 700 (a block less 324) and 1,500 (two blocks) compile nothing. The
    # numbers are the formulas' own, event by event, in whichever block they fall.
    from jaxsiren.sirens import catalog

    key = jax.random.key(5)
    z, dl = np.linspace(0.1, 3.0, 1500), np.asarray(pool.dl[:1500])
    sigma_inst, rho = 0.01 * dl, np.linspace(12.0, 80.0, 1500)
    idx = np.arange(1500) + 17
    budget = js.ErrorBudget.full()  # every term of the budget non-zero
    cosmo = js.FlatLambdaCDM(H0=67.8, Om=0.308)
    first = catalog._observe(key, idx[:3], z[:3], dl[:3], sigma_inst[:3], rho[:3], cosmo, budget)
    with count_compiles() as n:
        mid = catalog._observe(key, idx[:700], z[:700], dl[:700], sigma_inst[:700], rho[:700], cosmo, budget)
        full = catalog._observe(key, idx, z, dl, sigma_inst, rho, cosmo, budget)
    assert n[0] == 0
    for a, b, c in zip(first, mid, full, strict=True):
        np.testing.assert_array_equal(a, c[:3])
        np.testing.assert_array_equal(b, c[:700])
    # Against the formulas evaluated directly (2 d_L/rho exactly; lensing and the
    # quadrature sum to rounding; d_obs's noise is each event's own fold_in(key, i) draw).
    sigma_0, s_lens, s_pv, s_z, s_tot, d_obs = full
    np.testing.assert_array_equal(sigma_0, 2.0 * dl / rho)
    np.testing.assert_allclose(s_lens, 0.066 * ((1 - (1 + z) ** -0.25) / 0.25) ** 1.8 * dl, rtol=1e-14)
    assert np.all(s_pv > 0) and np.all(s_z > 0)  # their formulas: tests/test_error_budget.py
    np.testing.assert_allclose(s_tot, np.sqrt(sigma_inst**2 + s_lens**2 + s_pv**2 + s_z**2), rtol=1e-15)
    noise = np.array([float(jax.random.normal(jax.random.fold_in(key, int(i)))) for i in idx[[0, 999, 1499]]])
    np.testing.assert_allclose(
        d_obs[[0, 999, 1499]], dl[[0, 999, 1499]] + s_tot[[0, 999, 1499]] * noise, rtol=1e-15
    )


def test_geometry_and_noise_called_on_values_compile_one_program(count_compiles):
    # An eager antenna pattern or noise-curve evaluation is one compiled program (it was
    # ~25 and ~8, one per array operation); new detector angles, times or frequencies of
    # the same shapes compile nothing. Traced (the detector an input, as in the SNR and
    # Fisher programs) the function is inlined: the caller's jaxpr holds its operations,
    # no nested program, so those programs are the ones they were without it.
    from jaxsiren.gw.psd import psd

    det = js.network("ET").detectors[0]
    # 37 sky points and 29 frequencies: shapes no other test uses, so the first calls
    # compile here whichever test files this worker ran before.
    sky = [np.linspace(0.1, 3.0, 37), np.linspace(0.0, 6.0, 37), np.linspace(0.0, 3.0, 37)]
    with count_compiles() as n:
        fp, fx = js.antenna_pattern(det, *sky, 600.0)
    assert n[0] == 1
    moved = eqx.tree_at(lambda d: (d.gamma, d.latitude), det, (0.4, -0.2))
    with count_compiles() as n:
        js.antenna_pattern(moved, *sky, 1200.0)
        psd(det.noise, np.linspace(5.0, 500.0, 29))
        psd(det.noise, np.linspace(3.0, 900.0, 29))
    assert n[0] == 1  # the psd's program; the second frequencies reuse it
    # The compiled values are those of the operations traced inline (a caller's vmap),
    # to rounding (XLA fuses the two programs differently).
    one = jax.vmap(lambda th, ph, ps: js.antenna_pattern(det, th, ph, ps, 600.0))(*sky)
    np.testing.assert_allclose(np.asarray(fp), np.asarray(one[0]), rtol=0, atol=1e-15)
    np.testing.assert_allclose(np.asarray(fx), np.asarray(one[1]), rtol=0, atol=1e-15)
    jaxpr = jax.make_jaxpr(lambda d, th: js.antenna_pattern(d, th, 0.3, 0.2))(as_traced(det), 0.5)
    nested = {e.params["name"] for e in jaxpr.jaxpr.eqns if "name" in e.params}  # jnp's own jits
    assert not nested & {"antenna_pattern", "polarization_axes", "arm_vectors", "source_direction"}, nested


def test_waveform_called_on_values_compiles_one_program(count_compiles):
    # An eager strain is one compiled program (it was 34, one per array operation): a new
    # event of the same shapes compiles nothing; earth_rotation, a Python flag the
    # waveform branches on, is part of the program (one more for False). Traced, the
    # waveform is inlined, so the SNR and Fisher programs are the ones they were.
    det = js.network("ET+CE").detectors[3]
    f = np.geomspace(1.0, 2000.0, 23)  # a length no other test uses
    ev = js.SourceParams(mc=1.5, eta=0.24, dl=2000.0, theta=1.1, phi=0.4, psi=2.0, v=0.7, tc=5000.0)
    with count_compiles() as n:
        h = js.strain(ev, det, f)
    assert n[0] == 1
    with count_compiles() as n:
        js.strain(eqx.tree_at(lambda e: (e.dl, e.mc, e.tc), ev, (900.0, 3.0, 10.0)), det, f)
        js.strain(ev, det, f, earth_rotation=False)
        js.strain(ev, det, f, False)
    assert n[0] == 1  # earth_rotation=False, by keyword or position
    # The compiled values are those traced inline (a caller's vmap), to rounding: moduli
    # to 1e-14; phases (~6e7 rad at 1 Hz) to ~1e-15 relative, i.e. ~1e-7 rad absolute,
    # so the complex values to 1e-7 of the largest.
    one = jax.vmap(lambda m: js.strain(eqx.tree_at(lambda e: e.mc, ev, m), det, f))(np.array([1.5]))[0]
    scale = float(np.max(np.abs(one)))
    np.testing.assert_allclose(np.abs(h), np.abs(one), rtol=1e-14)
    np.testing.assert_allclose(np.asarray(h), np.asarray(one), rtol=0, atol=1e-7 * scale)
    jaxpr = jax.make_jaxpr(lambda e: js.strain(e, det, f))(as_traced(ev))
    nested = {e.params["name"] for e in jaxpr.jaxpr.eqns if "name" in e.params}
    assert not nested & {"strain", "strain_phase", "strain_envelope", "pn_phase", "amplitude"}, nested


def test_counterpart_and_prior_called_on_values_compile_one_program(count_compiles):
    # An eager peak flux of a jet in an instrument is one program (it was 17); a prior's
    # draw from normal deviates one, and a new sigma_v (an input) none. A jet of the other
    # profile (a static field: another branch) is another program.
    from jaxsiren.sirens import counterpart

    v = np.linspace(-1.0, 1.0, 31)  # a length no other test uses
    jet, inst = counterpart.jet("gaussian-gw170817"), counterpart.instrument("Fermi-GBM")
    with count_compiles() as n:
        flux = counterpart.peak_flux_per_core_luminosity(jet, inst, 0.5, 2800.0, v)
        draws = js.FaceOnPrior(0.1).v_from_deviate(v)
    assert n[0] == 2
    with count_compiles() as n:
        counterpart.peak_flux_per_core_luminosity(
            eqx.tree_at(lambda j: j.theta_c, jet, 0.1), inst, 0.7, 4e3, v
        )
        js.FaceOnPrior(0.3).v_from_deviate(v)
    assert n[0] == 0
    # Against the operations traced inline (a caller's vmap over the sources): 1e-13
    # relative leaves room for XLA fusing the logs and exponentials of the two programs
    # differently (~1e-14 seen).
    one = jax.vmap(lambda x: counterpart.peak_flux_per_core_luminosity(jet, inst, 0.5, 2800.0, x))(v)
    np.testing.assert_allclose(np.asarray(flux), np.asarray(one), rtol=1e-13)
    np.testing.assert_array_equal(np.asarray(draws), np.clip(1.0 - np.abs(0.1 * v), 0.0, 1.0))


def test_an_imr_network_compiles_once_for_every_batch_size(pool, count_compiles):
    # One (network, waveform) pair: new batch sizes and new parameter values (spins too)
    # reuse its chunk program. One interferometer and a small grid keep the compile short.
    net = js.network(js.et_triangle()[:1], n_freq=41, waveform="IMRPhenomD")
    base = take(pool, 0, 600)
    with_spins = js.SourceParams(**{**vars(base), "chi1": np.full(600, 0.1), "chi2": np.full(600, -0.2)})
    js.snr(with_spins, net)
    with count_compiles() as n:
        rho = {m: np.asarray(js.snr(take(with_spins, 0, m), net)) for m in (257, 300, 599)}
        other = np.asarray(js.snr(js.SourceParams(**{**vars(with_spins), "chi1": np.full(600, 0.3)}), net))
    assert n[0] == 0
    np.testing.assert_array_equal(rho[300], rho[599][:300])
    assert not np.array_equal(other[:599], rho[599])  # the spin moved every SNR, compiling nothing
