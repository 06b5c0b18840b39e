"""Any network from Python and from TOML: shipped curves, named sites, L / triangle / 2L,
``[[network.detector]]`` configurations and their errors (issue 10, part 1)."""

import math
from importlib import resources

import numpy as np
import pytest

import jaxsiren as js
from jaxsiren.gw import detectors, psd
from jaxsiren.study import assemble, config

network_module = js.network_module


def test_config_name_lists_match_the_library():
    # config imports no JAX, so it keeps its own copies of the names.
    assert config.NETWORKS == tuple(network_module.NETWORKS)
    assert config.SITES == tuple(detectors.SITES)
    assert config.CURVES == tuple(psd.BUILTIN_CURVES)
    assert config.DEFAULT_THRESHOLDS == network_module.THRESHOLDS
    assert config.WAVEFORMS == tuple(js.WAVEFORMS)


@pytest.mark.parametrize("name", list(psd.BUILTIN_CURVES))
def test_every_shipped_curve_loads_with_its_provenance(name):
    curve = js.noise_curve(name)
    assert np.all(np.diff(curve.log_f) > 0) and np.all(np.isfinite(curve.log_psd))
    # Every sensitive curve has its minimum ASD between 1e-25 and 3e-24 /sqrt(Hz), 100-400 Hz.
    i = int(np.argmin(curve.log_psd))
    assert 1e-25 < math.exp(0.5 * curve.log_psd[i]) < 3e-24
    assert 100 < math.exp(curve.log_f[i]) < 400
    note = resources.files("jaxsiren").joinpath("data", "psd", "PROVENANCE.md").read_text()
    assert psd.BUILTIN_CURVES[name][0] in note


def test_site_orientations_against_published_bisectors():
    # GWFAST 1.1.2 gives the arm bisector counter-clockwise from East for H1, L1, Virgo
    # (170.9992, 242.7164, 115.5676 deg); KAGRA's correct value is 74.604
    # (counterparts_and_sites.md 4.4). Ours: gamma + 45 deg for an L.
    for site, bisector in (("LIGO-Hanford", 170.9992), ("LIGO-Livingston", 242.7164), ("Virgo", 115.5676),
                           ("KAGRA", 74.604)):  # fmt: skip
        assert (detectors.SITES[site].gamma_deg + 45.0) % 360 == pytest.approx(bisector, abs=2e-3)
    a, b = js.network("ET-2L").detectors, js.network("ET-2L-45").detectors
    assert float(b[1].gamma) - float(a[1].gamma) == pytest.approx(math.pi / 4)
    assert a[0].zeta == b[0].zeta == math.pi / 2
    # A triangle's three V's close: their tensors sum to zero (the null stream).
    tri = detectors.site_detectors("ET-Sardinia", name="T")
    total = sum(np.asarray(js.detector_tensor(d)) for d in tri)
    np.testing.assert_allclose(total, 0.0, atol=1e-15)


def test_noise_scale_scales_the_snr(cosmo):
    ev = js.SourceParams(mc=1.2 * 1.5, eta=0.249, dl=js.luminosity_distance(cosmo, 0.5), theta=1.0, phi=2.0,
                         psi=0.3, v=0.9)  # fmt: skip
    det = detectors.site_detectors("CE-USA")[0]
    quiet = js.network((det,), n_freq=41)
    noisy = js.network((detectors.l_shaped("x", det.latitude, det.longitude, det.gamma, det.noise, 2.0),),
                       n_freq=41)  # fmt: skip
    # S_n -> a^2 S_n divides every whitened strain by a: rho by a exactly.
    assert float(js.snr(ev, noisy)) == pytest.approx(float(js.snr(ev, quiet)) / 2.0, rel=1e-14)


TOML = """
name = "mine"
snr_threshold = 10.0
sigma_v = 0.01

[network]
name = "ET-2L+CE-AUS"

[[network.detector]]
site = "ET-Sardinia"
shape = "L"
curve = "ET-15-XYL"

[[network.detector]]
name = "CE-South"
latitude = -34.0
longitude = 145.0
gamma = 20.0
shape = "L"
curve = "CE-40"
noise_scale = 1.5
"""


def test_toml_network_builds_and_round_trips(tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text(TOML)
    cfg = config.load_configuration(path)
    net = assemble.network_of(cfg, n_freq=41)
    assert [d.name for d in net.detectors] == ["ET-Sardinia", "CE-South"]
    ce = net.detectors[1]
    assert (ce.noise.name, ce.noise_scale) == ("CE-40", 1.5)
    assert float(ce.gamma) == pytest.approx(math.radians(20.0))
    assert float(ce.latitude) == pytest.approx(math.radians(-34.0))
    again = tmp_path / "again.toml"
    again.write_text(cfg.to_toml())
    assert config.load_configuration(again) == cfg


def test_toml_network_with_a_curve_file(tmp_path):
    f = np.geomspace(5, 2000, 50)
    (tmp_path / "asd.txt").write_text("\n".join(f"{x} {1e-23 * (1 + (20 / x) ** 4)}" for x in f))
    cfg = config.Configuration(
        "file", snr_threshold=8.0,
        network={"detector": [{"site": "CE-USA", "curve": str(tmp_path / "asd.txt")}]},
    )  # fmt: skip
    net = assemble.network_of(cfg, n_freq=41)
    assert net.detectors[0].noise.f_min == pytest.approx(5.0)


@pytest.mark.parametrize(
    "detector, message",
    [
        ({"site": "Mars"}, r"network.detector\[0\].site must be one of"),
        ({"site": "CE-USA", "curve": "CE-80"}, r"network.detector\[0\].curve must be one of"),
        ({"site": "CE-USA", "latitude": 95.0}, r"network.detector\[0\].latitude \[deg\] must be"),
        ({"latitude": 10.0, "longitude": 0.0, "shape": "L", "curve": "A+"}, r"missing \['gamma'\]"),
        ({"site": "CE-USA", "shape": "Y"}, r"network.detector\[0\].shape"),
        ({"site": "CE-USA", "arm": 3}, r"unknown key\(s\) \['arm'\]"),
    ],
)
def test_bad_network_entries_name_the_field(detector, message):
    with pytest.raises(ValueError, match=message):
        config.Configuration("x", snr_threshold=8.0, network={"detector": [detector]})


def test_bad_curve_files_name_the_field_and_line(tmp_path):
    bad = tmp_path / "bad.txt"
    for text, message in (("1 1e-23\n3 2e-23\n2 3e-23\n", "frequencies must increase"),
                          ("1 1e-23 5\n2 2e-23 5\n", "expected 2 columns")):  # fmt: skip
        bad.write_text(text)
        cfg = config.Configuration(
            "x", snr_threshold=8.0, network={"detector": [{"site": "CE-USA", "curve": str(bad)}]}
        )
        with pytest.raises(ValueError, match=rf"network.detector\[0\].curve: .*bad.txt, line \d: {message}"):
            assemble.network_of(cfg)
    with pytest.raises(ValueError, match="snr_threshold is required"):
        config.Configuration("x", network={"detector": [{"site": "CE-USA"}]})


def test_cli_simulate_on_a_toml_network(tmp_path):
    from jaxsiren import cli

    path = tmp_path / "mine.toml"
    path.write_text(TOML.replace('curve = "CE-40"', 'curve = "CE-4O"'))
    assert (
        cli.main(["--quiet", "simulate", str(path), "--events", "5", "--out", str(tmp_path / "c.csv")]) == 2
    )
