import importlib

import jax
import numpy as np
import pytest
from scipy import stats

import jaxsiren as js

catalog = importlib.import_module("jaxsiren.catalog")
population = importlib.import_module("jaxsiren.population")


def simulate(net, seed=3, n=200, batch_size=512, prior=None):
    return catalog.simulate_catalog(
        jax.random.key(seed),
        network=net,
        population=population.Population(),
        prior=prior or js.FaceOnPrior(0.05),
        cosmo=js.FlatLambdaCDM(H0=67.8, Om=0.308),
        snr_threshold=8.0,
        n_events=n,
        batch_size=batch_size,
        metadata={"configuration": {"name": "test"}},
    )


@pytest.fixture(scope="module")
def cat(net_et):
    return simulate(net_et)


def test_catalog_invariants(cat):
    assert len(cat) == 200 and np.all(cat.snr > 8.0)
    assert cat.n_drawn >= 200 and cat.acceptance_rate == 200 / cat.n_drawn
    assert np.all(np.diff(cat.index) > 0) and cat.index[-1] == cat.n_drawn - 1
    np.testing.assert_allclose(cat.sigma_tot**2, cat.sigma_inst**2 + cat.sigma_lens**2, rtol=1e-13)
    np.testing.assert_allclose(cat.sigma_0, 2 * cat.dl / cat.snr, rtol=1e-14)
    # Gamma_dd = rho^2/d_L^2 (the SNR of the selection and the Fisher matrix agree).
    np.testing.assert_allclose(cat.fisher_dl_dl, cat.snr**2 / cat.dl**2, rtol=1e-11)
    assert cat.fisher.shape == (200, 2, 2)
    mean, std = cat.snr_stats()
    assert mean > 8.0 and std > 0.0


def test_mock_distances_are_gaussian(cat):
    pulls = (cat.d_obs - cat.dl) / cat.sigma_tot
    # 200 standard normals: KS p > 1e-3 unless the draws are wrong.
    assert stats.kstest(pulls, "norm").pvalue > 1e-3


def test_determinism(cat, net_et):
    other = simulate(net_et, batch_size=1024)
    for field in catalog.COLUMNS.values():
        np.testing.assert_array_equal(getattr(other, field), getattr(cat, field), err_msg=field)
    assert other.n_drawn == cat.n_drawn
    different = simulate(net_et, seed=4, n=20)
    assert not np.array_equal(different.z, cat.z[:20])


@pytest.mark.parametrize("suffix", [".csv", ".npz"])
def test_round_trip(cat, tmp_path, suffix):
    path = catalog.write_catalog(cat, tmp_path / f"cat{suffix}")
    back = catalog.read_catalog(path)
    for field in catalog.COLUMNS.values():
        np.testing.assert_array_equal(getattr(back, field), getattr(cat, field), err_msg=field)
    assert back.n_drawn == cat.n_drawn and back.metadata == cat.metadata
    assert sorted(p.name for p in tmp_path.iterdir()) == [f"cat{suffix}"]  # no temporary left


def test_atomic_write_leaves_nothing_half_written(cat, tmp_path, monkeypatch):
    target = tmp_path / "cat.npz"
    catalog.write_catalog(cat.subset(slice(0, 5)), target)
    before = target.read_bytes()

    def broken(*args, **kwargs):
        raise KeyboardInterrupt("interrupted mid-write")

    monkeypatch.setattr(np, "savez", broken)
    with pytest.raises(KeyboardInterrupt):
        catalog.write_catalog(cat, target)
    assert target.read_bytes() == before  # the old file is intact
    assert [p.name for p in tmp_path.iterdir()] == ["cat.npz"]  # and no temporary is left


def test_malformed_catalogs(cat, tmp_path):
    path = catalog.write_catalog(cat.subset(slice(0, 3)), tmp_path / "c.csv")
    text = path.read_text().splitlines()
    bad = tmp_path / "bad.csv"
    bad.write_text("\n".join([text[0], text[1].replace("sigma_tot_Mpc", "sigma"), *text[2:]]))
    with pytest.raises(ValueError, match=r"bad.csv.*missing columns \['sigma_tot_Mpc'\]"):
        catalog.read_catalog(bad)
    bad.write_text("\n".join(text[1:]))
    with pytest.raises(ValueError, match="bad.csv"):
        catalog.read_catalog(bad)
    bad.write_text("\n".join([text[0], text[1], "1,2,3"]))
    with pytest.raises(ValueError, match="malformed catalog"):
        catalog.read_catalog(bad)
    with pytest.raises(FileNotFoundError):
        catalog.read_catalog(tmp_path / "none.csv")
    with pytest.raises(ValueError, match=".csv or .npz"):
        catalog.write_catalog(cat, tmp_path / "c.txt")


def test_bad_arguments(net_et):
    with pytest.raises(ValueError, match="batch_size"):
        simulate(net_et, batch_size=1000)
    with pytest.raises(ValueError, match="n_events"):
        simulate(net_et, n=0)
