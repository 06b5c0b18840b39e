import importlib

import jax
import numpy as np
import pytest
from scipy import stats

import jaxsiren as js

catalog = importlib.import_module("jaxsiren.sirens.catalog")
catalog_io = importlib.import_module("jaxsiren.sirens.catalog_io")
population = importlib.import_module("jaxsiren.sirens.population")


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
    path = catalog_io.write_catalog(cat, tmp_path / f"cat{suffix}")
    back = catalog_io.read_catalog(path)
    for field in catalog.COLUMNS.values():
        np.testing.assert_array_equal(getattr(back, field), getattr(cat, field), err_msg=field)
    assert back.n_drawn == cat.n_drawn and back.metadata == cat.metadata
    assert sorted(p.name for p in tmp_path.iterdir()) == [f"cat{suffix}"]  # no temporary left


def test_atomic_write_leaves_nothing_half_written(cat, tmp_path, monkeypatch):
    target = tmp_path / "cat.npz"
    catalog_io.write_catalog(cat.subset(slice(0, 5)), target)
    before = target.read_bytes()

    def broken(*args, **kwargs):
        raise KeyboardInterrupt("interrupted mid-write")

    monkeypatch.setattr(np, "savez", broken)
    with pytest.raises(KeyboardInterrupt):
        catalog_io.write_catalog(cat, target)
    assert target.read_bytes() == before  # the old file is intact
    assert [p.name for p in tmp_path.iterdir()] == ["cat.npz"]  # and no temporary is left


def test_malformed_catalogs(cat, tmp_path):
    path = catalog_io.write_catalog(cat.subset(slice(0, 3)), tmp_path / "c.csv")
    text = path.read_text().splitlines()
    bad = tmp_path / "bad.csv"
    bad.write_text("\n".join([text[0], text[1].replace("sigma_tot_Mpc", "sigma"), *text[2:]]))
    with pytest.raises(ValueError, match=r"bad.csv.*missing columns \['sigma_tot_Mpc'\]"):
        catalog_io.read_catalog(bad)
    bad.write_text("\n".join(text[1:]))
    with pytest.raises(ValueError, match="bad.csv"):
        catalog_io.read_catalog(bad)
    bad.write_text("\n".join([text[0], text[1], "1,2,3"]))
    with pytest.raises(ValueError, match="malformed catalog"):
        catalog_io.read_catalog(bad)
    with pytest.raises(FileNotFoundError):
        catalog_io.read_catalog(tmp_path / "none.csv")
    with pytest.raises(ValueError, match=".csv or .npz"):
        catalog_io.write_catalog(cat, tmp_path / "c.txt")


def test_bad_arguments(net_et):
    with pytest.raises(ValueError, match="batch_size"):
        simulate(net_et, batch_size=1000)
    with pytest.raises(ValueError, match="n_events"):
        simulate(net_et, n=0)


STREAM_ARGS = dict(
    population=population.Population(),
    prior=js.FaceOnPrior(0.05),
    cosmo=js.FlatLambdaCDM(H0=67.8, Om=0.308),
    snr_threshold=8.0,
    batch_size=512,
    metadata={"configuration": {"name": "test"}},
)


class Interrupt(Exception):
    pass


def stream(out, net, progress=None):
    return js.stream_catalog(
        out, jax.random.key(5), n_events=400, part_size=200, network=net, progress=progress, **STREAM_ARGS
    )


def folder_bytes(path):
    return {p.relative_to(path).as_posix(): p.read_bytes() for p in sorted(path.rglob("*")) if p.is_file()}


def test_stream_resumes_to_the_uninterrupted_folder(tmp_path, net_et):
    whole = stream(tmp_path / "whole", net_et)
    assert whole.complete and len(whole) == 400 and len(list(whole.parts())) == 2
    # A part is simulate_catalog of fold_in(key, part): checked against a direct call.
    direct = catalog.simulate_catalog(
        jax.random.fold_in(jax.random.key(5), 1), network=net_et, n_events=200, **STREAM_ARGS
    )
    second = list(whole.parts())[1]
    for field in catalog.COLUMNS.values():
        np.testing.assert_array_equal(getattr(second, field), getattr(direct, field), err_msg=field)
    np.testing.assert_array_equal(whole.column("z")[200:], direct.z)
    assert whole.n_drawn == sum(p.n_drawn for p in whole.parts())

    def stop_in_second_part(n, drawn):
        if n > 200:
            raise Interrupt

    with pytest.raises(Interrupt):
        stream(tmp_path / "cut", net_et, progress=stop_in_second_part)
    cut = js.open_stream(tmp_path / "cut")
    # Only the finished part is listed, and nothing half-written is left behind.
    assert not cut.complete and len(cut) == 200
    assert sorted(p.name for p in (tmp_path / "cut").iterdir()) == ["index.json", "part-00000"]
    resumed = stream(tmp_path / "cut", net_et)
    assert resumed.complete
    assert folder_bytes(tmp_path / "cut") == folder_bytes(tmp_path / "whole")
    joined = resumed.to_catalog()
    assert len(joined) == 400 and joined.n_drawn == whole.n_drawn


def test_stream_refuses_other_settings(tmp_path, net_et):
    stream(tmp_path / "s", net_et)
    with pytest.raises(ValueError, match="other settings"):
        js.stream_catalog(
            tmp_path / "s", jax.random.key(6), n_events=400, part_size=200, network=net_et, **STREAM_ARGS
        )
    (tmp_path / "f").write_text("x")
    with pytest.raises(NotADirectoryError):
        stream(tmp_path / "f", net_et)
    with pytest.raises(FileNotFoundError, match="no streamed catalog"):
        js.open_stream(tmp_path)


def test_batches_grow_with_the_detection_fraction():
    from jaxsiren.sirens.catalog import next_batch
    from jaxsiren.sirens.population import DRAW_BLOCK

    assert next_batch(100, 0, 0, 4096) == 256  # before any draw: as if all were detected
    assert next_batch(1000, 0, 0, 4096) == DRAW_BLOCK  # 1,250 needed: one whole block
    assert next_batch(8, 92, 256, 4096) == 256  # 8 more at 36%: 28 sources
    assert next_batch(500, 500, 1000, 16384) == 4096  # 1,250 more sources at 50%
    assert next_batch(100, 0, 256, 16384) == 16384  # none yet: >= 1/256, capped
    assert next_batch(100, 0, 256, 1024) == 1024  # a user's smaller largest batch


def test_imr_catalog_carries_spins_and_tides_through_its_file(tmp_path):
    # A tidal IMR waveform on one ET interferometer, a population with spins and tides: the
    # catalog selects and analyses with them, and its file keeps them.
    net = js.network(js.et_triangle()[:1], waveform="IMRPhenomD_NRTidalv2")
    cat = catalog.simulate_catalog(
        jax.random.key(5), network=net, population=population.Population(spin_max=0.05, lambda_14=190.0),
        prior=js.FaceOnPrior(0.05), cosmo=js.FlatLambdaCDM(H0=67.8, Om=0.308), snr_threshold=8.0,
        n_events=16, batch_size=256,
    )  # fmt: skip
    assert set(cat.spins_tides()) == {"chi1", "chi2", "lambda1", "lambda2"}
    # Its SNRs are those of its parameters (another batch shape: rounding apart).
    np.testing.assert_allclose(np.asarray(js.snr(cat.params, net)), cat.snr, rtol=1e-13)
    # Gamma_dd = rho^2/d_L^2 holds for any (2,2)-mode waveform (h is proportional to 1/d_L).
    np.testing.assert_allclose(cat.fisher_dl_dl, cat.snr**2 / cat.dl**2, rtol=1e-11)
    back = catalog_io.read_catalog(catalog_io.write_catalog(cat, tmp_path / "imr.csv"))
    for f in ("chi1", "lambda2"):
        np.testing.assert_array_equal(getattr(back, f), getattr(cat, f))
    assert back.subset(np.arange(3)).chi2.shape == (3,)
