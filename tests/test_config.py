import math

import pytest

from jaxsiren.study import config


def test_presets_match_the_paper():
    a, b, c, d = (config.preset(k) for k in "ABCD")
    assert (a.network, a.sigma_v, a.threshold) == ("ET+CE", 0.05, 12.0)
    assert (b.network, b.sigma_v) == ("ET+CE", 0.003)
    assert (c.network, c.sigma_v, c.threshold) == ("ET", 0.05, 8.0)
    assert (d.network, d.sigma_v) == ("ET", 0.003)
    assert config.preset("B-jet").jet_width == pytest.approx(math.acos(1 - 0.003))
    assert config.preset("B-jet").jet_width == pytest.approx(0.0775, abs=1e-4)  # paper: 0.077
    assert config.preset("C-measured").prior == "measured_v"
    assert config.preset("B-kistler").sfr == "kistler"
    with pytest.raises(ValueError, match="unknown configuration 'E'"):
        config.preset("E")


def test_toml_round_trip(tmp_path):
    cfg = config.preset("D-jet").replace(n_events=50, seed=7, pop3=True)
    path = tmp_path / "d.toml"
    path.write_text(cfg.to_toml())
    assert config.load_configuration(path) == cfg


@pytest.mark.parametrize(
    "changes, message",
    [
        ({"network": "LIGO"}, "network must be one of"),
        ({"sigma_v": 0.0}, "sigma_v must be a number in"),
        ({"sigma_v": 2.0}, "sigma_v"),
        ({"Om": 1.2}, "Om"),
        ({"n_events": 0}, "n_events"),
        ({"n_events": 10.5}, "n_events"),
        ({"prior": "flat"}, "prior"),
        ({"sigma_iota": -1.0}, "sigma_iota"),
        ({"seed": -3}, "seed"),
        ({"method": "mcmc"}, "method"),
    ],
)
def test_validation(changes, message):
    with pytest.raises(ValueError, match=message):
        config.preset("A").replace(**changes)


def test_unknown_keys_and_bad_files(tmp_path):
    with pytest.raises(ValueError, match=r"unknown configuration key\(s\) \['sigmav'\]"):
        config.Configuration.from_dict({"name": "x", "sigmav": 0.1})
    bad = tmp_path / "bad.toml"
    bad.write_text('network = "ET"\nsigma_v = "wide"\n')
    with pytest.raises(ValueError, match="bad.toml"):
        config.load_configuration(bad)
    bad.write_text("network = [\n")
    with pytest.raises(ValueError, match="cannot read configuration"):
        config.load_configuration(bad)
    # The file's stem names the configuration when the file does not.
    ok = tmp_path / "mine.toml"
    ok.write_text('network = "ET"\nsigma_v = 0.01\n')
    assert config.load_configuration(ok).name == "mine"


def test_counterpart_and_marginalised_presets(tmp_path):
    b = config.preset("B-jet-gbm")
    assert (b.network, b.jet, b.instrument, b.prior) == (
        "ET+CE",
        "power-law-salafia2023",
        "Fermi-GBM",
        "implied",
    )
    assert config.preset("D-jet-gbm").network == "ET"
    m = config.preset("C-marginalised")
    assert m.fisher == "marginalised" and m.nuisance_widths == {"theta": 0.0, "phi": 0.0}
    assert config.preset("C").nuisance_widths is None  # the paper's block
    # A TOML round trip keeps the nuisance table, infinite widths included.
    cfg = m.replace(nuisance_prior={"tc": 0.01, "psi": math.inf, "theta": 0.0})
    path = tmp_path / "m.toml"
    path.write_text(cfg.to_toml())
    assert config.load_configuration(path) == cfg.replace(name="C-marginalised")
    with pytest.raises(ValueError, match='nuisance_prior needs fisher = "marginalised"'):
        config.preset("C").replace(nuisance_prior={"tc": 0.01})
    with pytest.raises(ValueError, match="local_rate"):
        b.replace(local_rate=-1.0)


def test_the_counterpart_example_loads():
    from pathlib import Path

    path = Path(__file__).parent.parent / "examples" / "jet_theseus_marginalised.toml"
    cfg = config.load_configuration(path)
    assert (cfg.jet, cfg.instrument, cfg.fisher) == ("gaussian-gw170817", "THESEUS-XGIS", "marginalised")
    assert cfg.nuisance_widths == {"theta": 0.0, "phi": 0.0, "tc": 0.01}


def test_implied_prior_sources_default_and_range():
    import importlib

    rates = importlib.import_module("jaxsiren.analysis.rates")
    assert config.Configuration("x").implied_prior_sources == rates.IMPLIED_PRIOR_SOURCES
    with pytest.raises(ValueError, match="implied_prior_sources"):
        config.Configuration("x", implied_prior_sources=10)
