"""The inclination prior conditioned on redshift: the pooled prior is its mixture, nearby
events are seen further off axis, and catalogs analyse each event with its redshift's.
(Injection and recovery, where only the conditioned prior recovers H0: tests/
test_redshift_selection.py, with the rest of the GRB-selected likelihood.)"""

import numpy as np
import pytest

from jaxsiren.sirens.conditioned_prior import Z_EDGES, redshift_bin
from jaxsiren.study import assemble, config

CFG = config.Configuration(
    "r", network="ET+CE", jet="power-law-salafia2023", instrument="Fermi-GBM", prior="implied"
)


@pytest.fixture(scope="module")
def joint():
    return assemble.joint_rates_of(CFG, 16384)


def test_pooled_prior_is_the_mixture_of_the_binned_ones(joint):
    """Sum over bins of weight x density = the pooled density (the same node sums, split by
    redshift), and the weights sum to 1; nearby joint events are seen further off axis
    (mean iota falls with z: > 5 deg below z = 0.1, < 2.5 deg beyond z = 0.5)."""
    pz = joint.prior_by_z
    assert pz.weights.sum() == pytest.approx(1.0, rel=1e-12)
    iota = np.asarray(joint.prior.iota)
    pooled = np.exp(np.asarray(joint.prior.log_density))
    pooled /= np.trapezoid(pooled, iota)
    mix = np.zeros_like(iota)
    for w, p in zip(pz.weights, pz.priors, strict=True):
        d = np.exp(np.asarray(p.log_density))
        mix += w * d / np.trapezoid(d, iota)
    # Bins below MIN_BIN_WEIGHT carry the pooled prior: their share of the error, < 1e-3 x 15.
    np.testing.assert_allclose(mix, pooled, atol=2e-2 * pooled.max())
    edges = np.asarray(Z_EDGES)
    near, far = (
        pz.mean_iota_deg[edges[1:] <= 0.1],
        pz.mean_iota_deg[(edges[:-1] >= 0.5) & (pz.weights > 0.01)],
    )
    assert np.all(near > 5.0) and np.all(far < 2.5)
    assert redshift_bin(0.0) == 0 and redshift_bin(1e9) == len(Z_EDGES) - 2


def test_implied_prior_catalog_analyses_each_event_with_its_redshift_prior(joint):
    """A GRB-selected catalog with prior "implied" gives each event the d_L error of its own
    redshift bin's prior (checked one event at a time against `distance_error`), not the
    pooled one's."""
    from jaxsiren.sirens.distance_errors import distance_error
    from jaxsiren.study import pipeline

    cat = pipeline.simulate(CFG.replace(n_events=12), implied=joint)
    pz = joint.prior_by_z
    fim = np.stack([np.stack([cat.fisher_dl_dl, cat.fisher_dl_v], -1),
                    np.stack([cat.fisher_dl_v, cat.fisher_v_v], -1)], -2)  # fmt: skip
    own, pooled = [], []
    for n in range(len(cat.z)):
        args = fim[n : n + 1], cat.dl[n : n + 1], cat.v[n : n + 1]
        own.append(float(distance_error(*args, pz.priors[redshift_bin(cat.z[n])]).sigma[0]))
        pooled.append(float(distance_error(*args, joint.prior).sigma[0]))
    # The same function on the same block: equal to rounding (batched against one at a time).
    np.testing.assert_allclose(cat.sigma_inst, own, rtol=1e-10)
    assert np.max(np.abs(np.asarray(own) / np.asarray(pooled) - 1.0)) > 1e-3
