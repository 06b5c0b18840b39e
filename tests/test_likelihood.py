"""The full zero-noise GW likelihood (`jaxsiren.gw.likelihood`) and the NUTS check of the
Fisher errors built on it (`jaxsiren.analysis.fisher_check`).

Independent references: the Fisher matrix of jacfwd (the likelihood's Hessian at the
truth is exactly Re<d_i h|d_j h>), a dense sum on 2^15 nodes per detector for relative
binning, and the exact (d_L, v) posterior for the sampler.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxsiren as js
from jaxsiren.analysis.fisher_check import check_event
from jaxsiren.gw import likelihood
from jaxsiren.gw.fisher import ALL_PARAMETERS, parameter_values
from jaxsiren.sirens.exact_posterior import DistancePrior


@pytest.fixture(scope="module")
def event():
    net = js.network("ET+CE")
    ev = js.SourceParams(mc=1.82, eta=0.24, dl=1500.0, theta=1.0, phi=2.0, psi=0.7, v=0.5, tc=100.0, phic=1.0)
    return (
        net,
        ev,
        parameter_values(ev, ALL_PARAMETERS),
        np.asarray(js.fisher_matrix(ev, net, ALL_PARAMETERS)),
    )


def test_hessian_at_the_truth_is_the_fisher_matrix(event):
    # -d^2 ln L at the truth = Re<d_i h|d_j h> exactly: the dense grid against the Fisher
    # matrix's product-rule quadrature. Measured: the marginal sigmas agree to 1.4e-5; 1e-4.
    net, ev, x0, fim = event
    hess = -np.asarray(jax.jit(jax.hessian(lambda x: likelihood.dense_log_likelihood(x, ev, net)))(x0))
    np.testing.assert_allclose(
        np.sqrt(np.diag(np.linalg.inv(hess))), np.sqrt(np.diag(np.linalg.inv(fim))), rtol=1e-4
    )


def test_relative_binning_against_the_dense_sum(event):
    # Random points at 0.3 to 5 Fisher sigmas (9-D): measured |delta ln L| <= 7e-3, while
    # ln L itself runs to -12 and departs from the Fisher quadratic by up to 15% (the
    # reason for the likelihood); 0.02, far below what moves a posterior.
    net, ev, x0, fim = event
    het = jax.jit(likelihood.heterodyne, static_argnums=(2,))(ev, net, likelihood.N_BINS)
    binned = jax.jit(lambda x: likelihood.log_likelihood(x, ev, net, het))
    dense = jax.jit(lambda x: likelihood.dense_log_likelihood(x, ev, net))
    assert float(binned(x0)) == pytest.approx(0.0, abs=1e-9)
    chol = np.linalg.cholesky(np.linalg.inv(fim))
    rng = np.random.default_rng(0)
    for radius in (0.3, 1.0, 3.0, 5.0):
        for _ in range(3):
            z = rng.normal(size=9)
            x = x0 + chol @ (radius * z / np.linalg.norm(z))
            assert float(binned(x)) == pytest.approx(float(dense(x)), abs=0.02), radius


def test_nuts_follows_the_exact_posterior_where_the_fisher_one_fails(event):
    # rho = 36 at v = 0.5 on ET+CE with all nine parameters free: the marginalised Fisher
    # block gives sigma_dL = 164 Mpc, NUTS on the full likelihood ~330, the exact (d_L, v)
    # posterior of that block ~335 (the nuisance parameters are near Gaussian; (d_L, v)
    # is not). NUTS's Monte Carlo error on a standard deviation with 2 x 500 draws
    # (R-hat <= 1.05) is ~5-10%: NUTS within 20% of the exact, and twice the Fisher.
    net, ev, _, _ = event
    c = check_event(jax.random.key(0), ev, net, js.FlatPrior(), DistancePrior.euclidean(2e4),
                    n_warmup=300, n_samples=500)  # fmt: skip
    assert c.rhat < 1.05
    assert c.sigma_nuts == pytest.approx(c.sigma_exact, rel=0.2)
    assert c.sigma_nuts > 1.6 * c.sigma_fisher
    assert np.isfinite(c.bias_nuts) and jnp.isfinite(c.bias_exact)


def test_validate_fisher_command(tmp_path, capsys):
    # The documented command end to end on a small catalog (short chains: this checks the
    # plumbing, the numbers are the test above's and benchmarks/bench_posterior.py's).
    import json

    from jaxsiren import cli

    path = tmp_path / "B.csv"
    assert cli.main(["--quiet", "simulate", "B", "--events", "12", "--out", str(path)]) == 0
    out = tmp_path / "check.json"
    args = [
        "validate-fisher",
        str(path),
        "--events",
        "2",
        "--warmup",
        "30",
        "--samples",
        "30",
        "--out",
        str(out),
    ]
    assert cli.main(args) == 0
    rows = json.loads(out.read_text())
    assert len(rows) == 2 and rows[0]["snr"] < rows[1]["snr"]
    assert all(np.isfinite(r[k]) for r in rows for k in ("sigma_nuts", "sigma_fisher", "sigma_exact"))
    assert "| SNR | iota [deg] |" in capsys.readouterr().out
    assert cli.main(["validate-fisher", str(path), "--events", "13"]) == 2
    assert "events must be in [1, 12]" in capsys.readouterr().err
