"""Throughput of the exact (d_L, v) posterior (`exact_distance_error`): events per second,
zero-noise and noise-averaged (5 x 5 Gauss-Hermite realisations), after compilation, for a
batch of BNS on ET+CE with the flat and the paper's face-on prior; the Fisher-based
"posterior" error of the same events beside it, and the exact error from their (d_L, v)
Fisher blocks (``distance_error(..., "exact")``, what catalogs with method = "exact" run).

Usage: python benchmarks/bench_exact_posterior.py [--small]
"""

import argparse
import sys

import jax

jax.config.update("jax_enable_x64", True)

sys.path.insert(0, __file__.rsplit("/", 1)[0])
import numpy as np
from _common import emit, timed
from _events import bns_batch

import jaxsiren as js
from jaxsiren.gw.fisher import polarisation_fisher
from jaxsiren.gw.network import polarisation_snr2

parser = argparse.ArgumentParser()
parser.add_argument("--small", action="store_true", help="1,024 events")
args = parser.parse_args()
n = 1024 if args.small else 8192
ev = jax.tree.map(np.asarray, bns_batch(n, seed=3))
plus, cross = (np.asarray(x) for x in polarisation_snr2(ev, js.network("ET+CE")))
fim = np.asarray(polarisation_fisher(plus, cross, ev.dl, ev.v))
m = min(n, 512)
sub = [x[:m] for x in (plus, cross, ev.dl, ev.v)]


def exact(prior, noise=False):
    args = sub if noise else (plus, cross, ev.dl, ev.v)
    return js.exact_distance_error(*args, prior, noise=noise).sigma


for name, prior in (("flat", js.FlatPrior()), ("face_on_0.05", js.FaceOnPrior(0.05))):
    _, t_exact, sigma_exact = timed(exact, prior)
    _, t_fisher, sigma_fisher = timed(js.distance_error, fim, ev.dl, ev.v, prior)
    _, t_noise, _ = timed(exact, prior, True, repeat=1)
    # From the (d_L, v) Fisher block (what catalogs with method = "exact" run).
    _, t_block, _ = timed(js.distance_error, fim, ev.dl, ev.v, prior, "exact")
    ratio = np.asarray(sigma_exact) / np.asarray(sigma_fisher.sigma)
    quantiles = [round(float(q), 4) for q in np.quantile(ratio, [0.1, 0.5, 0.9])]
    emit(
        {
            "bench": "exact_posterior",
            "prior": name,
            "n_events": n,
            "zero_noise_events_per_s": round(n / t_exact, 1),
            "noise_averaged_events_per_s": round(m / t_noise, 1),
            "from_fisher_block_events_per_s": round(n / t_block, 1),
            "fisher_posterior_events_per_s": round(n / t_fisher, 1),
            "exact_over_fisher_sigma_quantiles": quantiles,
        }
    )
