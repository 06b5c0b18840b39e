"""The selection term of a GRB-selected sample (ET+CE, power-law jet, Fermi-GBM): seconds to
tabulate it (`redshift_selection_of`, first call and steady state), and a NUTS posterior of
(H0, Om) from 1,000 GRB-selected events with and without it (4 chains, 1,000 + 2,000
steps; the first call compiles, the second is timed).

Usage: python benchmarks/bench_selection.py
"""

import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

jax.config.update("jax_enable_x64", True)

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from _common import emit

import jaxsiren as js
from jaxsiren.sirens.error_budget import lensing_error
from jaxsiren.study import assemble

cfg = js.preset("B-jet-gbm").replace(network="ET+CE")
cosmo = assemble.cosmology_of(cfg)
times = []
for _ in range(2):
    t0 = time.perf_counter()
    sel = assemble.redshift_selection_of(cfg)
    times.append(time.perf_counter() - t0)
emit({"bench": "redshift_selection", "n_z": int(sel.ln_z.shape[0]), "n_r": int(sel.log_g.shape[1]),
      "first_call_s": round(times[0], 2), "run_s": round(times[1], 2)})  # fmt: skip

joint = assemble.joint_rates_of(cfg)
ev = joint.events
p = ev.weight / ev.weight.sum()
pick = np.asarray(jax.random.choice(jax.random.key(0), p.shape[0], (1000,), p=jnp.asarray(p)))
z, dl, v = ev.z[pick], np.asarray(ev.params.dl)[pick], np.asarray(ev.params.v)[pick]
sigma = np.asarray(joint.prior_by_z.distance_error(ev.fisher[pick], dl, v, z).sigma)
sigma = np.hypot(sigma, np.asarray(lensing_error(z, dl)))
d_obs = dl + sigma * np.random.default_rng(1).standard_normal(dl.shape)
for selection in (None, sel):
    runs = []
    for seed in range(2):
        t0 = time.perf_counter()
        post = js.sample_posterior(jax.random.key(seed), cosmo, z, d_obs, sigma, selection=selection)
        runs.append(time.perf_counter() - t0)
    emit({"bench": "nuts", "selection_term": selection is not None, "n_events": 1000,
          "first_call_s": round(runs[0], 2), "run_s": round(runs[1], 2),
          "sigma_H0": round(float(post.std[0]), 4), "sigma_Om": round(float(post.std[1]), 4),
          "min_ess": round(float(post.ess.min()))})  # fmt: skip
