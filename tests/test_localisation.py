"""Sky areas from the full Fisher matrix (`jaxsiren.sky_area`).

Independent references: the (theta, phi) block of numpy's inverse of the full Fisher
matrix, the scaling of the area with the Fisher matrix and with cl (identities of the
Gaussian), central finite differences, and GWFAST's own areas (benchmarks/peers/).
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxsiren as js
from jaxsiren.gw.fisher import ALL_PARAMETERS

WRT = ALL_PARAMETERS


@pytest.fixture(scope="module")
def events(cosmo):
    # Three sources of different loudness and sky position, on ET+CE (well localised) and
    # on ET alone (tens to thousands of deg^2).
    z = np.array([0.05, 0.2, 0.6])
    ev = js.SourceParams(
        mc=1.2 * (1 + z), eta=np.full(3, 0.2496), dl=np.asarray(js.luminosity_distance(cosmo, z)),
        theta=np.array([0.4, 1.3, 2.6]), phi=np.array([0.3, 2.3, 5.0]), psi=np.array([0.1, 0.9, 2.0]),
        v=np.array([0.9, 0.5, -0.7]), tc=np.array([0.0, 3e4, 6e4]), phic=np.array([0.2, 1.0, 4.0]),
    )  # fmt: skip
    fims = {name: js.fisher_matrix(ev, js.network(name, n_freq=61), WRT) for name in ("ET+CE", "ET")}
    return ev, fims


def _area_numpy(fim, theta, cl):
    """Omega_cl [deg^2] from the (theta, phi) block of numpy's inverse of the full matrix."""
    i, j = WRT.index("theta"), WRT.index("phi")
    cov = np.linalg.inv(np.asarray(fim))
    det = cov[:, i, i] * cov[:, j, j] - cov[:, i, j] ** 2
    return -2 * np.pi * np.log(1 - cl) * np.abs(np.sin(theta)) * np.sqrt(det) * (180 / np.pi) ** 2


@pytest.mark.parametrize("name", ["ET+CE", "ET"])
def test_area_is_the_block_of_the_inverse(events, name):
    ev, fims = events
    area = np.asarray(js.sky_area(fims[name], ev, WRT))
    # numpy's 9x9 inverse loses ~log10(cond) ~ 7-9 digits on these matrices; the Schur
    # complement of the nuisance block (Jacobi-scaled eigendecomposition) loses fewer.
    # 1e-5 relative is above both and far below any physical difference.
    np.testing.assert_allclose(area, _area_numpy(fims[name], ev.theta, 0.9), rtol=1e-5)
    assert np.all(
        np.asarray(js.sky_area(fims["ET+CE"], ev, WRT)) < np.asarray(js.sky_area(fims["ET"], ev, WRT))
    )


def test_scaling_identities(events):
    ev, fims = events
    fim = fims["ET+CE"]
    base = np.asarray(js.sky_area(fim, ev, WRT))
    # Fisher x s (every SNR x sqrt(s)): every covariance / s, the area / s, exactly.
    np.testing.assert_allclose(np.asarray(js.sky_area(4.0 * fim, ev, WRT)), base / 4.0, rtol=1e-12)
    # The Gaussian's cl region grows as the chi^2_2 quantile -2 ln(1 - cl).
    for cl in (0.5, 0.68, 0.99):
        ratio = np.asarray(js.sky_area(fim, ev, WRT, cl=cl)) / base
        np.testing.assert_allclose(ratio, np.log(1 - cl) / np.log(0.1), rtol=1e-12)
    # Any order of wrt gives the same area: permute the matrix with its names.
    perm = np.random.default_rng(0).permutation(len(WRT))
    shuffled = np.asarray(fim)[:, perm][:, :, perm]
    np.testing.assert_allclose(
        np.asarray(js.sky_area(shuffled, ev, tuple(WRT[k] for k in perm))), base, rtol=1e-10
    )


def test_priors_shrink_the_area(events):
    ev, fims = events
    fim = fims["ET"]
    free = np.asarray(js.sky_area(fim, ev, WRT))
    nuisance = [p for p in WRT if p not in ("theta", "phi")]
    known = np.asarray(js.sky_area(fim, ev, WRT, prior={p: 0.0 for p in nuisance}))
    # Every other parameter known: the area of the (theta, phi) block itself, inverted.
    i, j = WRT.index("theta"), WRT.index("phi")
    blk = np.asarray(fim)[:, [i, j]][:, :, [i, j]]
    direct = (
        2 * np.pi * np.log(10) * np.abs(np.sin(ev.theta)) / np.sqrt(np.linalg.det(blk)) * (180 / np.pi) ** 2
    )
    np.testing.assert_allclose(known, direct, rtol=1e-10)
    # A GRB's trigger time (10 ms) is information: the area can only shrink.
    timed = np.asarray(js.sky_area(fim, ev, WRT, prior={"tc": 0.01}))
    assert np.all(known <= timed) and np.all(timed <= free * (1 + 1e-9))


def test_gradient_against_finite_differences(events):
    ev, fims = events
    fim = jnp.asarray(fims["ET+CE"][1])
    one = jax.tree.map(lambda x: x[1], ev)
    # d Omega / d F along a symmetric direction (the Fisher matrix stays symmetric and
    # positive definite), and d Omega / d theta. The marginal (theta, phi) block is a small
    # difference of large terms, so the area is strongly curved along F: at a step of 1e-4
    # of F's own scale per entry the h^2 truncation is 6e-6 relative (measured), at 1e-6 it
    # is ~6e-10, and round-off eps Omega/(h Omega') ~ 1e-10; 1e-7 covers both. For theta,
    # 1e-5 rad: truncation ~1e-10, round-off ~1e-11.
    rng = np.random.default_rng(1)
    a = rng.normal(size=fim.shape)
    direction = jnp.asarray((a + a.T) / 2) * jnp.sqrt(jnp.outer(jnp.diag(fim), jnp.diag(fim)))

    def area_f(t):
        return js.sky_area(fim + t * direction, one, WRT)

    h = 1e-6
    fd = (area_f(h) - area_f(-h)) / (2 * h)
    assert float(jax.grad(area_f)(0.0)) == pytest.approx(float(fd), rel=1e-7)

    def area_theta(theta):
        return js.sky_area(
            fim, js.SourceParams(**{**{k: getattr(one, k) for k in js.SOURCE_FIELDS}, "theta": theta}), WRT
        )

    h = 1e-5
    fd = (area_theta(one.theta + h) - area_theta(one.theta - h)) / (2 * h)
    assert float(jax.grad(area_theta)(jnp.asarray(one.theta))) == pytest.approx(float(fd), rel=1e-7)


def test_no_information_is_infinite_not_nan(events):
    ev, fims = events
    fim = np.array(fims["ET+CE"])
    fim[0] = 0.0  # no information at all in the first event
    area = js.sky_area(fim, ev, WRT)
    assert np.isinf(area[0]) and np.all(np.isfinite(area[1:]))
    grad = jax.grad(lambda f: jnp.sum(jnp.where(jnp.isfinite(a := js.sky_area(f, ev, WRT)), a, 0.0)))(
        jnp.asarray(fim)
    )
    assert np.all(np.isfinite(grad))


def test_bad_input_is_named(events):
    ev, fims = events
    with pytest.raises(ValueError, match="theta and phi"):
        js.sky_area(np.eye(2)[None], ev, ("dl", "v"))
    with pytest.raises(ValueError, match="cl must lie in"):
        js.sky_area(fims["ET"], ev, WRT, cl=1.0)
    with pytest.raises(ValueError, match="fim must end in"):
        js.sky_area(fims["ET"][:, :8, :8], ev, WRT)
    bad = np.array(fims["ET"])
    bad[0, 0, 1] += 1e-3 * np.sqrt(bad[0, 0, 0] * bad[0, 1, 1])
    with pytest.raises(ValueError, match="symmetric"):
        js.sky_area(bad, ev, WRT)
    bad[0, 0, 1] = np.nan
    with pytest.raises(ValueError, match="finite"):
        js.sky_area(bad, ev, WRT)
    # Not a Fisher matrix but symmetric: negative definite localises nothing.
    assert np.all(np.isinf(np.asarray(js.sky_area(-np.asarray(fims["ET"]), ev, WRT))))


def test_catalog_sky_area_column(tmp_path):
    from jaxsiren.sirens import catalog_io
    from jaxsiren.study import pipeline

    cfg = js.preset("A").replace(n_events=24, sky_areas=True)
    cat = pipeline.simulate(cfg)
    plain = pipeline.simulate(cfg.replace(sky_areas=False))
    # The same events and errors; only the column is added.
    np.testing.assert_array_equal(cat.sigma_tot, plain.sigma_tot)
    assert plain.omega90 is None and "omega90_deg2" not in plain.columns()
    # The column is sky_area of the full Fisher matrix of the events, every other parameter free.
    net = js.network("ET+CE")
    fim = js.fisher_matrix(cat.params, net, WRT)
    np.testing.assert_allclose(cat.omega90, np.asarray(js.sky_area(fim, cat.params, WRT)), rtol=1e-10)
    for suffix in (".csv", ".npz"):
        back = catalog_io.read_catalog(catalog_io.write_catalog(cat, tmp_path / f"c{suffix}"))
        np.testing.assert_array_equal(back.omega90, cat.omega90)
    back = catalog_io.read_catalog(catalog_io.write_catalog(plain, tmp_path / "p.csv"))
    assert back.omega90 is None
    summary = pipeline.sky_area_summary(cat)
    assert summary["omega90_deg2_quantiles"]["0.5"] == pytest.approx(float(np.median(cat.omega90)))
    assert pipeline.sky_area_summary(plain) == {}
