"""The inclination prior conditioned on redshift: the pooled prior is its mixture, nearby
events are seen further off axis, and catalogs analyse each event with its redshift's.
(Injection and recovery, where only the conditioned prior recovers H0: tests/
test_redshift_selection.py, with the rest of the GRB-selected likelihood.)"""

import jax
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


def test_prior_table_gives_each_event_its_rows_error_in_both_methods(joint):
    """`distance_error` with a `PriorTable` and `prior_index`: each event's error is the one
    its row's `TabulatedPrior` gives alone, for the Fisher posterior and the exact one (the
    same functions, batched against one at a time: rtol 1e-10); bad combinations are
    refused by name."""
    from jaxsiren.sirens.distance_errors import distance_error
    from jaxsiren.sirens.exact_posterior import DistancePrior
    from jaxsiren.sirens.priors import PriorTable

    ev = joint.events
    pick = np.linspace(0, len(ev.z) - 1, 9).astype(int)
    fim, dl, v, z = ev.fisher[pick], np.asarray(ev.params.dl)[pick], np.asarray(ev.params.v)[pick], ev.z[pick]
    table = joint.prior_by_z.table()
    idx = redshift_bin(z)
    dprior = DistancePrior.euclidean(3e4)
    for method, kw in (("posterior", {}), ("exact", {"distance_prior": dprior})):
        batched = np.asarray(distance_error(fim, dl, v, table, method, prior_index=idx, **kw).sigma)
        alone = []
        for n in range(len(z)):
            one = (x[n : n + 1] for x in (fim, dl, v))
            alone.append(float(distance_error(*one, table.select(idx[n]), method, **kw).sigma[0]))
        np.testing.assert_allclose(batched, alone, rtol=1e-10)
    with pytest.raises(ValueError, match="prior_index"):
        distance_error(fim, dl, v, table)
    with pytest.raises(ValueError, match="prior_index"):
        distance_error(fim, dl, v, joint.prior, prior_index=idx)
    with pytest.raises(ValueError, match="prior_index: integers in"):
        distance_error(fim, dl, v, table, prior_index=idx + 100)
    with pytest.raises(ValueError, match="share one iota grid"):
        PriorTable.stack([joint.prior, joint.prior.__class__.from_density(np.linspace(0, 1, 9), np.ones(9))])


def test_design_forecast_analyses_each_source_with_its_redshift_prior(joint):
    """`Design.from_config` with prior "implied" carries the binned prior as a `PriorTable`:
    the traced forecast gives each source its bin's error (against `distance_error` with
    the bin's prior, source by source: rtol 1e-10), not the pooled prior's (> 1% apart for
    some of the GRB-detectable sources)."""
    import equinox as eqx

    import jaxsiren as js
    from jaxsiren.sirens.distance_errors import distance_error
    from jaxsiren.study import design as dz

    cfg = CFG.replace(n_events=200)
    design = js.Design.from_config(cfg)
    assert isinstance(design.analysis_prior, js.PriorTable)
    sample = js.population_sample(cfg, jax.random.key(4), 512, tilt=True)
    terms = dz.forecast_terms(design, sample)
    v = np.asarray(dz.inclination_of(design, sample.xi))
    fim, dl, z = np.asarray(terms.fisher_dl_v[0]), np.asarray(sample.params.dl), np.asarray(sample.z)
    seen = np.nonzero(np.asarray(terms.weight[0]) > 1e-6)[0][:12]
    priors = joint.prior_by_z.priors
    alone = [
        float(distance_error(*(x[n : n + 1] for x in (fim, dl, v)), priors[redshift_bin(z[n])]).sigma[0])
        for n in seen
    ]
    np.testing.assert_allclose(np.asarray(terms.sigma_inst[0])[seen], alone, rtol=1e-10)
    pooled = dz.forecast_terms(eqx.tree_at(lambda d: d.analysis_prior, design, joint.prior), sample)
    ratio = np.asarray(terms.sigma_inst[0])[seen] / np.asarray(pooled.sigma_inst[0])[seen]
    assert np.max(np.abs(ratio - 1.0)) > 1e-2, ratio
    assert np.isfinite(float(js.forecast(design, sample).sigma_H0_over_H0))
