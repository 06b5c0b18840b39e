"""NUTS wall time and effective samples per second for 1,000 events (catalog A),
4 chains x (1,000 warmup + 2,000 samples), compile time apart, both chain methods;
and the Lambda-CDM Fisher forecast of the same catalog.

Usage: python benchmarks/bench_inference.py [--small]
"""

import argparse
import importlib
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)

sys.path.insert(0, __file__.rsplit("/", 1)[0])
import numpy as np
from _common import emit

from jaxsiren.study import config, pipeline

inference = importlib.import_module("jaxsiren.analysis.inference")

parser = argparse.ArgumentParser()
parser.add_argument("--small", action="store_true", help="200 events, 500 samples")
args = parser.parse_args()

cfg = config.preset("A").replace(n_events=200 if args.small else 1000)
cat = pipeline.simulate(cfg)
cosmo = pipeline.cosmology_of(cfg)
z, d, s = inference.catalog_data(cat)
n_samples = 500 if args.small else 2000
for method in ("sequential", "vectorized"):
    runs = []
    for seed in range(3):
        t0 = time.perf_counter()
        post = inference.sample_posterior(
            jax.random.key(seed), cosmo, z, d, s, n_samples=n_samples, chain_method=method
        )
        runs.append((time.perf_counter() - t0, post))
    first = runs[0][0]
    best, post = min(runs[1:], key=lambda r: r[0])
    emit(
        {
            "bench": "nuts",
            "chain_method": method,
            "n_events": len(cat),
            "chains": 4,
            "warmup": 1000,
            "samples": n_samples,
            "compile_plus_first_s": round(first, 2),
            "run_s": round(best, 3),
            "ess": [round(float(e)) for e in post.ess],
            "ess_per_s": [round(float(e) / best) for e in post.ess],
            "rhat": [round(float(r), 4) for r in post.rhat],
            "sigma": [float(x) for x in post.std],
        }
    )
t0 = time.perf_counter()
sig = np.asarray(inference.fisher_sigmas(cosmo, z, s))
emit(
    {
        "bench": "lcdm_fisher",
        "n_events": len(cat),
        "s": round(time.perf_counter() - t0, 4),
        "sigma": sig.tolist(),
    }
)
