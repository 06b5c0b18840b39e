"""GP H(z) reconstruction: time to train (4 starts) and to predict d_L, d_L' and H on a
200-point grid, for 1,000 events (catalog A) and for 10,000 synthetic events.

Usage: python benchmarks/bench_gp.py [--small]
"""

import argparse
import importlib
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)

sys.path.insert(0, __file__.rsplit("/", 1)[0])
import jax.numpy as jnp
import numpy as np
from _common import emit, peak_rss_mb

import jaxsiren as js
from jaxsiren import config, pipeline

gp = importlib.import_module("jaxsiren.gp")

parser = argparse.ArgumentParser()
parser.add_argument("--small", action="store_true", help="1,000 events only")
args = parser.parse_args()

cat = pipeline.simulate(config.preset("A"))
sets = {1000: (cat.z, cat.d_obs, cat.sigma_tot)}
if not args.small:
    # 10^4 events: catalog A's error model (sigma_tot/d_L interpolated in z) on fresh z.
    rng = np.random.default_rng(0)
    z = rng.choice(cat.z, 10_000) * (1 + 0.01 * rng.normal(size=10_000))
    cosmo = js.FlatLambdaCDM(67.8, 0.308)
    dl = np.asarray(js.luminosity_distance(cosmo, jnp.asarray(z)))
    order = np.argsort(cat.z)
    rel = np.interp(z, cat.z[order], (cat.sigma_tot / cat.dl)[order])
    sets[10_000] = (z, dl * (1 + rel * rng.normal(size=z.size)), dl * rel)

for n, (z, d, s) in sets.items():
    for attempt in ("first (compile)", "second"):
        t0 = time.perf_counter()
        fit = gp.fit_gp(z, d, s)
        t_train = time.perf_counter() - t0
        t0 = time.perf_counter()
        h = gp.hubble_from_distances(gp.reconstruct(fit, jnp.linspace(0.0, float(np.max(z)), 200)))
        jax.block_until_ready(h.sigma)
        t_pred = time.perf_counter() - t0
        emit(
            {
                "bench": "gp",
                "n_events": n,
                "call": attempt,
                "train_s": round(t_train, 3),
                "predict_s": round(t_pred, 3),
                "z_10pct": gp.depth_of_precision(h),
                "peak_rss_mb": round(peak_rss_mb(), 1),
            }
        )
