"""Design optimisation (optimistix) against brute force, and the sigma_v root (issue 10, part 4)."""

import math

import jax
import numpy as np
import pytest

import jaxsiren as js
from jaxsiren.study import optimise


@pytest.fixture(scope="module")
def setup_b():
    cfg = js.preset("B")
    design = js.Design.from_config(cfg, n_freq=41)
    return design, js.population_sample(cfg, jax.random.key(1), 128)


def test_optimum_matches_a_grid_scan(setup_b):
    design, sample = setup_b
    (knob,) = optimise.parse_knobs(design, "gamma:CE-AUS")
    assert (knob.lo, knob.hi) == (0.0, math.pi / 2)  # an L's patterns repeat every pi/2
    grid = np.linspace(knob.lo, knob.hi, 9)
    sigma, slope = optimise.scan(design, sample, knob, grid)
    res = optimise.optimise(design, sample, (knob,), n_starts=2, max_steps=40)
    best = res["best"]
    # The optimiser's optimum lies within one grid spacing of the grid's minimum, and is at
    # least as good as every grid point (up to the optimiser's tolerance).
    assert abs(best["optimum"][0] - grid[np.argmin(sigma)]) <= grid[1] - grid[0]
    assert best["sigma_H0_over_H0"] <= sigma.min() * (1 + 1e-6)
    # The scan's autodiff slopes change sign around the minimum.
    i = int(np.argmin(sigma))
    assert slope[max(i - 1, 0)] <= 0 <= slope[min(i + 1, grid.size - 1)]
    with pytest.raises(ValueError, match="unknown knob"):
        optimise.parse_knobs(design, "gamma:LIGO")


def test_sigma_v_for_a_target(setup_b):
    design, sample = setup_b
    base = float(js.forecast(design, sample).sigma_H0_over_H0)
    target = 1.3 * base
    root = optimise.sigma_v_for(design, sample, target)
    assert root["sigma_H0_over_H0"] == pytest.approx(target, rel=1e-4)
    assert root["sigma_v"] > float(design.sigma_v) and root["dsigma_dsigma_v"] > 0
    assert np.isnan(optimise.sigma_v_for(design, sample, 1e-6)["sigma_v"])  # unreachable


def test_periodic_gamma_is_wrapped(setup_b):
    design, _ = setup_b
    (knob,) = optimise.parse_knobs(design, "gamma:CE-AUS")
    assert knob.periodic
    x = optimise._wrap(np.array([math.pi / 2 + 0.1]), (knob,))
    assert x[0] == pytest.approx(0.1)


def test_design_cli_bad_knob_exit_2(tmp_path):
    from jaxsiren import cli

    args = ["--quiet", "design", "C", "--free", "tilt:ET1", "--n-sources", "8", "--out", str(tmp_path / "d")]
    assert cli.main(args) == 2
    assert not (tmp_path / "d").exists()
