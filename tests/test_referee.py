"""The `referee` stage of `reproduce` at small sizes: what the smoke run leaves to the full
run (the duty-cycled "-realistic" twins of A-D and the sky areas), checked against the
identities that tie its numbers together."""

import re

import numpy as np
import pytest

import jaxsiren as js
from jaxsiren.study import pipeline, referee
from jaxsiren.study.assemble import cosmology_of


def _cfg_of(name):
    return js.preset(name).replace(n_events=16)


@pytest.fixture(scope="module")
def stage():
    cats = {k: pipeline.simulate(_cfg_of(k)) for k in "ABCD"}
    out = referee.run_stage(
        cats, _cfg_of, lambda name, fn: fn(), lambda *a: None,
        seed=3, realistic=True, n_sky=8, duty_cycles=(0.85,),
    )  # fmt: skip
    return cats, out


def test_budget_rows_and_twins(stage):
    cats, out = stage
    for k, e in out["budget"].items():
        assert set(e) >= {"paper budget", "full budget", "realistic"}
        # The paper row is the catalog's own Fisher forecast, recomputed independently.
        cfg = _cfg_of(k)
        s = np.asarray(js.fisher_sigmas(cosmology_of(cfg), cats[k].z, cats[k].sigma_tot))
        assert e["paper budget"]["sigma_H0_over_H0"] == pytest.approx(s[0] / cfg.H0, rel=1e-12)
        for label in ("paper budget", "full budget", "realistic"):
            b = e[label]
            # n for 1% is N (sigma / 1%)^2 (sigma falls as 1/sqrt(N) at fixed per-event errors).
            assert b["n_for_1pct"] == pytest.approx(16 * (b["sigma_H0_over_H0"] / 0.01) ** 2, rel=1e-12)
        # The same events with more error terms can only lose precision.
        assert e["full budget"]["sigma_H0_over_H0"] >= e["paper budget"]["sigma_H0_over_H0"]
        # The twin observes at 85%: a network that is off part of the time accepts fewer.
        assert 0 < e["realistic"]["acceptance_rate"] <= 1


def test_sky_rows_are_rate_times_fraction(stage):
    _, out = stage
    assert set(out["sky"]) == {"ET, 85% duty cycle", "ET+CE, 85% duty cycle"}
    for s in out["sky"].values():
        assert s["detected_per_yr"] > 0
        for cut, frac in s["omega90_fraction_below_deg2"].items():
            assert s["per_yr_below_deg2"][cut] == pytest.approx(s["detected_per_yr"] * frac, rel=1e-12)
        q = s["omega90_deg2_quantiles"]
        assert q["0.1"] <= q["0.5"] <= q["0.9"]


def test_render_has_both_sections_and_no_nan(stage):
    _, out = stage
    text = "\n".join(referee.render(out))
    assert "## Error budget beyond the paper" in text and "## Sky localisation" in text
    assert text.count("| realistic |") == 4 and "full run (not `--fast`)" not in text
    assert not re.search(r"\bnan\b", text, flags=re.IGNORECASE)
    # Without twins and sky areas (the smoke run) the table says where they are made.
    smoke = {
        "budget": {k: {b: v for b, v in e.items() if b != "realistic"} for k, e in out["budget"].items()},
        "sky": {},
    }
    text = "\n".join(referee.render(smoke))
    assert "full run (not `--fast`)" in text and "## Sky localisation" not in text


def test_exact_check_and_exact_catalogs_agree(stage):
    _, out = stage
    for e in out["budget"].values():
        x = e["exact"]
        q = x["ratio_quantiles"]
        assert 0 < q["0.05"] <= q["0.5"] <= q["0.95"] and x["n_events"] == 16
        assert np.isfinite(x["sigma_H0_over_H0_exact"])
    # A catalog simulated with method "exact" carries the errors the check computes from
    # its Fisher blocks: the same sigma(H0) (the same code path, 1e-12), and its own
    # errors against themselves give a ratio of 1.
    cfg = _cfg_of("B").replace(method="exact")
    cat = pipeline.simulate(cfg)
    x = pipeline.exact_check(cat, cfg)
    s = np.asarray(js.fisher_sigmas(cosmology_of(cfg), cat.z, cat.sigma_tot))
    assert x["n_uninformative"] == 0
    assert x["sigma_H0_over_H0_exact"] == pytest.approx(s[0] / cfg.H0, rel=1e-12)
    assert x["ratio_quantiles"]["0.05"] == pytest.approx(1.0, rel=1e-12)
    assert x["ratio_quantiles"]["0.95"] == pytest.approx(1.0, rel=1e-12)


def test_marginalised_rows_with_exact_columns(stage):
    # What the full run adds beside each marginalised row (the smoke run leaves it out):
    # marginalising only removes information, so sigma(H0) grows from the paper's block to
    # the sky known to the sky free, under the Fisher and the exact errors alike.
    from jaxsiren.study import report

    cats, _ = stage
    rows = pipeline.marginalised_comparison(cats["B"], _cfg_of("B"), exact=True)
    assert list(rows) == ["paper", "sky known", "sky free"]
    s = [rows[k]["sigma_H0_over_H0"] for k in rows]
    x = [rows[k]["exact"]["sigma_H0_over_H0_exact"] for k in rows]
    assert s[0] <= s[1] <= s[2] and x[0] <= x[1] * (1 + 1e-9) and x[1] <= x[2] * (1 + 1e-9)
    text = "\n".join(
        report._render_counterparts({"marginalised": {"B": rows}, "rates": [], "jet_catalogs": {}}, {})
    )
    assert "| B | sky free |" in text and "exact: left out" in text
    assert not re.search(r"\bnan\b", text, flags=re.IGNORECASE)
    empty = "\n".join(report._render_counterparts({"marginalised": {}, "rates": [], "jet_catalogs": {}}, {}))
    assert "`--fast` leaves this section out" in empty
