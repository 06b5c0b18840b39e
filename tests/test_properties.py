"""Property tests of the public surface (hypothesis, bounded examples; issue 13 part 3).

Over the whole physical range (v in [0, 1] including exactly 1, eta up to 1/4, z up to 10,
any sky and polarization) the SNR and Fisher entry points give finite results or one clear
error, never NaN; Fisher matrices are symmetric positive semi-definite; `distance_error`
is finite and monotone in sigma_v; configurations and catalogs round-trip; fuzzed inputs
end in one clear error (exit status 2 from the CLI). Each batch holds at most 8 events, so
every example reuses one compiled chunk program (no compile per example).
"""

import math

import jax
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import jaxsiren as js
from jaxsiren import cli
from jaxsiren.sirens import catalog
from jaxsiren.study import config

SETTINGS = settings(
    max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
COSMO = js.FlatLambdaCDM(H0=67.8, Om=0.308)
NET = js.network("ET+CE", n_freq=41)

angle = st.floats(-10.0, 10.0, allow_nan=False)
events = st.lists(
    st.tuples(
        st.floats(1e-3, 10.0),  # z
        st.floats(0.5, 3.0),  # source-frame total mass [Msun]
        st.one_of(st.just(0.25), st.floats(0.05, 0.25)),  # eta, including exactly 1/4
        st.one_of(st.just(1.0), st.just(0.0), st.floats(0.0, 1.0)),  # v, including 0 and 1
        angle, angle, angle,  # theta, phi, psi (any real: the patterns are periodic)
        st.floats(0.0, 86164.0),  # t_c [s]
    ),
    min_size=1,
    max_size=8,
)  # fmt: skip


def as_params(rows):
    z, m, eta, v, theta, phi, psi, tc = (np.array(c, dtype=float) for c in zip(*rows, strict=True))
    return js.SourceParams(
        mc=m * eta**0.6 * (1 + z), eta=eta, dl=np.asarray(js.luminosity_distance(COSMO, z)),
        theta=theta, phi=phi, psi=psi, v=v, tc=tc,
    )  # fmt: skip


@SETTINGS
@given(events)
def test_snr_and_fisher_are_finite_and_psd(rows):
    ev = as_params(rows)
    rho = np.asarray(js.snr(ev, NET))
    assert np.all(np.isfinite(rho)) and np.all(rho >= 0)
    fim = np.asarray(js.fisher_matrix(ev, NET, js.PARAMETER_NAMES))
    assert np.all(np.isfinite(fim))
    np.testing.assert_array_equal(fim, np.swapaxes(fim, -1, -2))
    # PSD up to round-off: eigenvalues of the Jacobi-scaled matrix >= -1e-9 (double
    # precision on entries spanning ~20 orders of magnitude, scaled to unit diagonal).
    d = np.sqrt(np.einsum("nii->ni", fim))
    scaled = fim / (d[:, :, None] * d[:, None, :])
    assert np.all(np.linalg.eigvalsh(scaled) > -1e-9)


@SETTINGS
@given(
    st.lists(st.tuples(st.floats(1e-3, 10.0), st.floats(-10.0, 10.0)), min_size=1, max_size=4),
    st.floats(1e-4, 0.5),
    st.floats(1.01, 10.0),
)
def test_distance_error_finite_and_monotone_in_sigma_v(rows, sigma_v, factor):
    ev = as_params([(z, 2.7, 0.25, v, a, 2 * a, 3 * a, 100.0) for z, a in rows for v in (1.0, 0.9)])
    fim = js.fisher_matrix(ev, NET)
    narrow = np.asarray(js.distance_error(fim, ev.dl, ev.v, js.FaceOnPrior(sigma_v)).sigma)
    wide = np.asarray(js.distance_error(fim, ev.dl, ev.v, js.FaceOnPrior(sigma_v * factor)).sigma)
    assert np.all(np.isfinite(narrow)) and np.all(np.isfinite(wide))
    # A wider prior never shrinks the error (1e-12 relative: round-off of equal values).
    assert np.all(wide >= narrow * (1 - 1e-12))


bad_value = st.one_of(
    st.just(float("nan")), st.just(float("inf")), st.floats(-1e6, 0.0), st.floats(1.0001, 1e6)
)


@SETTINGS
@given(st.sampled_from(["mc", "eta", "dl", "v"]), bad_value)
def test_bad_source_parameters_raise_one_clear_error(field, value):
    good = dict(mc=1.2, eta=0.24, dl=100.0, theta=1.0, phi=1.0, psi=1.0, v=0.5)
    # Move a drawn value that happens to be physical out of its field's range.
    if np.isfinite(value):
        if field in ("mc", "dl") and value > 0:
            value = -value
        elif field == "eta" and 0 < value <= 0.25:
            value = 0.3
        elif field == "v" and abs(value) <= 1:
            value = -1.0 - abs(value) - 1e-3
    ev = js.SourceParams(**{**good, field: value})
    with pytest.raises(ValueError, match=field):
        js.snr(ev, NET)


@SETTINGS
@given(
    st.sampled_from(sorted(config.PRESETS)),
    st.integers(1, 10**6),
    st.integers(0, 2**31),
    st.floats(1e-3, 1.0),
)
def test_configuration_round_trip(tmp_path_factory, name, n, seed, sigma_v):
    cfg = config.preset(name).replace(n_events=n, seed=seed, sigma_v=sigma_v)
    path = tmp_path_factory.mktemp("cfg") / "c.toml"
    path.write_text(cfg.to_toml())
    assert config.load_configuration(path) == cfg


toml_junk = st.one_of(
    st.text(max_size=60),
    st.builds(
        lambda k, v: f"{k} = {v}\n",
        st.sampled_from(["network", "sigma_v", "n_events", "prior", "Om", "seed"]),
        st.sampled_from(['"LIGO"', "-1", "2.5", '"flat"', "[1, 2]", "true", "1e400", '"x"']),
    ),
)


@SETTINGS
@given(toml_junk)
def test_fuzzed_toml_is_one_clear_error_exit_2(tmp_path_factory, text):
    path = tmp_path_factory.mktemp("fuzz") / "bad.toml"
    path.write_text(text)
    try:
        config.load_configuration(path)
    except ValueError as exc:
        assert str(path) in str(exc) or "cannot read configuration" in str(exc)
        out = tmp_path_factory.mktemp("o") / "c.csv"
        assert cli.main(["--quiet", "simulate", str(path), "--events", "1", "--out", str(out)]) == 2
        assert not out.exists()  # nothing half-written
    # A file that happens to be valid is fine too (e.g. empty: every default).


@pytest.fixture(scope="module")
def small_cat():
    return catalog.simulate_catalog(
        jax.random.key(5), network=NET, population=js.Population(), prior=js.FaceOnPrior(0.05), cosmo=COSMO,
        snr_threshold=8.0, n_events=12, batch_size=256, metadata={"configuration": {"name": "p"}},
    )  # fmt: skip


@SETTINGS
@given(st.sampled_from([".csv", ".npz"]), st.lists(st.integers(0, 11), min_size=1, max_size=12, unique=True))
def test_catalog_write_read_identity(tmp_path_factory, small_cat, suffix, idx):
    sub = small_cat.subset(np.array(sorted(idx)))
    path = tmp_path_factory.mktemp("cat") / f"c{suffix}"
    back = js.read_catalog(js.write_catalog(sub, path))
    for field in catalog.COLUMNS.values():
        np.testing.assert_array_equal(getattr(back, field), getattr(sub, field))
    assert back.n_drawn == sub.n_drawn and back.metadata == sub.metadata


@SETTINGS
@given(st.text(max_size=200))
def test_fuzzed_csv_catalog_is_one_clear_error(tmp_path_factory, text):
    path = tmp_path_factory.mktemp("csv") / "c.csv"
    path.write_text(text)
    with pytest.raises(ValueError, match="malformed catalog"):
        js.read_catalog(path)
    assert cli.main(["--quiet", "fit", str(path)]) == 2


def test_v_exactly_one_with_no_prior_is_not_nan():
    ev = as_params([(0.5, 2.7, 0.25, 1.0, 1.0, 2.0, 0.3, 0.0)])
    err = js.distance_error(js.fisher_matrix(ev, NET), ev.dl, ev.v, None, method="posterior")
    assert np.all(np.isfinite(np.asarray(err.sigma))) and math.isfinite(float(err.sigma[0]))


# Any float64 a user can type: zero, subnormal, huge, negative, infinite, NaN.
any_float = st.floats(allow_nan=True, allow_infinity=True, width=64)
matrix_2x2 = st.tuples(any_float, any_float, any_float, st.booleans())


@SETTINGS
@given(
    st.lists(matrix_2x2, min_size=1, max_size=8), st.floats(0.0, 1.0), st.sampled_from(["posterior", "exact"])
)
def test_any_2x2_matrix_is_refused_or_finite_or_flagged(rows, v, method):
    # Whatever the entries (the whole float64 domain, symmetric or not): distance_error
    # either refuses the batch with one clear ValueError, or gives every event a sigma that
    # is finite, or +inf and flagged singular; never NaN in sigma or bias.
    fim = np.array([[[a, b], [b if sym else c, c]] for a, b, c, sym in rows], dtype=float)
    v = min(v, 1.0 - 1e-9) if method == "exact" else v  # "exact" refuses |v| = 1 (tested apart)
    try:
        err = js.distance_error(fim, 1000.0, v, js.FaceOnPrior(0.05), method)
    except ValueError as e:
        assert "fim" in str(e)
        return
    sigma, bias, singular = (np.asarray(x) for x in (err.sigma, err.bias, err.singular))
    assert not np.any(np.isnan(sigma)) and not np.any(np.isnan(bias))
    assert np.all(np.isfinite(sigma) | (np.isinf(sigma) & singular))
    assert np.all(sigma[np.isfinite(sigma)] >= 0)


# Finite entries up to 1e150: their products stay below float64's 1.8e308 (beyond, a
# Schur complement's products overflow to inf, and inf - inf is NaN in any code).
big_float = st.one_of(any_float, st.floats(-1e150, 1e150), st.sampled_from([0.0, 5e-324, -5e-324]))


@SETTINGS
@given(st.lists(st.tuples(big_float, big_float, big_float), min_size=4, max_size=4))
def test_any_nuisance_block_gives_a_finite_marginal_or_one_error(rows):
    # marginal_fisher of a symmetric 4x4 built from any float64 entries: one clear error
    # for what is not finite; else no NaN, whatever the block (indefinite, singular, zero).
    a = np.array([list(r) + [0.0] for r in rows], dtype=float)
    f = 0.5 * a + 0.5 * a.T  # halves first: a + a.T overflows for entries near float64 max
    if not np.all(np.isfinite(f)):
        with pytest.raises(ValueError, match="fim must be finite"):
            js.marginal_fisher(f, ("a", "b", "dl", "v"), keep=("dl", "v"))
        return
    if np.max(np.abs(f)) > 1e150:
        return  # beyond the products' range (above)
    pivots = np.abs(np.diag(f)[:2])
    pivots = pivots[pivots > 0]
    # The Schur complement itself, F_kn^2 / F_nn, leaves float64's range (in logs: the
    # quotient would overflow).
    if pivots.size and 2 * np.log(np.max(np.abs(f))) - np.log(np.min(pivots)) > np.log(1e300):
        return
    m = js.marginal_fisher(f, ("a", "b", "dl", "v"), keep=("dl", "v"))
    assert np.all(np.isfinite(np.asarray(m.fim)))


extreme_events = st.lists(
    st.tuples(
        st.one_of(st.floats(1e-6, 1e6), st.sampled_from([1e-6, 1e6])),  # detector-frame M_c [Msun], MC_RANGE
        st.one_of(st.floats(1e-6, 0.25), st.sampled_from([1e-6, 0.25])),  # eta to its ends
        st.one_of(st.floats(1e-3, 1e8), st.sampled_from([1e-3, 1e8, 1e300])),  # d_L [Mpc]
        st.sampled_from([-1.0, 0.0, 1.0, 0.999999999]),  # v at its boundaries
    ),
    min_size=1,
    max_size=8,
)  # fmt: skip


@SETTINGS
@given(extreme_events)
def test_extreme_sources_are_finite_or_silent(rows):
    # Beyond the physical range a user might still build: chirp masses over all of
    # MC_RANGE (1e-6 to 1e6 Msun; outside it, one clear error), eta from 1e-6, distances
    # from 1 kpc to 1e300 Mpc, v at its ends. A source whose signal lies outside every
    # band (too heavy: 2 f_LSO below f_lower) or is too far has SNR 0; nothing is NaN, and
    # the Fisher matrix is finite.
    mc, eta, dl, v = (np.array(c, dtype=float) for c in zip(*rows, strict=True))
    ev = js.SourceParams(mc=mc, eta=eta, dl=dl, theta=1.0, phi=2.0, psi=0.5, v=v, tc=0.0)
    rho = np.asarray(js.snr(ev, NET))
    assert np.all(np.isfinite(rho)) and np.all(rho >= 0)
    fim = np.asarray(js.fisher_matrix(ev, NET, ("dl", "v")))
    assert np.all(np.isfinite(fim))
    err = js.distance_error(fim, dl, np.clip(v, 0.0, 1.0), js.FaceOnPrior(0.05))
    assert not np.any(np.isnan(np.asarray(err.sigma)))
    # A chirp mass outside MC_RANGE (the smallest float, found by this test) is refused.
    with pytest.raises(ValueError, match="mc"):
        js.snr(js.SourceParams(mc=5e-324, eta=0.25, dl=1.0, theta=1.0, phi=2.0, psi=0.5, v=1.0), NET)
