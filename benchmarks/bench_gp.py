"""GP H(z) reconstruction: training (4 starts) and prediction of d_L, d_L' and H on a
200-point grid, dense and binned (`jaxsiren.analysis.gp`, module docstring), for catalog A's 1,000
events and for 10^4 and 10^5 synthetic events with catalog A's error model.

At 1,000 events both methods run and the binned one is compared with the dense one
(sigma_H/H over the data range, the 10% depth). Above that only the binned method runs:
a dense GP is O(N^3) per likelihood (``--dense-per-eval`` times one dense likelihood and
gradient at 10^4, what each BFGS step would cost).

Usage: python benchmarks/bench_gp.py [--small] [--dense-per-eval]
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
from jaxsiren.study import config, pipeline

gp = importlib.import_module("jaxsiren.analysis.gp")

parser = argparse.ArgumentParser()
parser.add_argument("--small", action="store_true", help="1,000 events only")
parser.add_argument(
    "--dense-per-eval", action="store_true", help="time one dense likelihood+gradient at 10^4"
)
args = parser.parse_args()

cat = pipeline.simulate(config.preset("A"))
sets = {1000: (cat.z, cat.d_obs, cat.sigma_tot)}


def synthetic(n, seed=0):
    """n events: catalog A's redshifts (jittered 1%) and its sigma_tot/d_L, interpolated in z."""
    rng = np.random.default_rng(seed)
    z = rng.choice(cat.z, n) * (1 + 0.01 * rng.normal(size=n))
    dl = np.asarray(js.luminosity_distance(js.FlatLambdaCDM(67.8, 0.308), jnp.asarray(z)))
    order = np.argsort(cat.z)
    rel = np.interp(z, cat.z[order], (cat.sigma_tot / cat.dl)[order])
    return z, dl * (1 + rel * rng.normal(size=n)), dl * rel


if not args.small:
    sets[10_000] = synthetic(10_000)
    sets[100_000] = synthetic(100_000)


def run(z, d, s, method):
    t0 = time.perf_counter()
    fit = gp.fit_gp(z, d, s, method=method)
    t_train = time.perf_counter() - t0
    t0 = time.perf_counter()
    grid = jnp.linspace(0.0, float(np.max(z)), 200)
    h = gp.hubble_from_distances(gp.reconstruct(fit, grid))
    jax.block_until_ready(h.sigma)
    return fit, h, t_train, time.perf_counter() - t0


dense = {}
for n, (z, d, s) in sets.items():
    methods = ("dense", "binned") if n <= 1000 else ("binned",)
    for method in methods:
        for attempt in ("first (compile)", "second"):
            fit, h, t_train, t_pred = run(z, d, s, method)
            rec = {
                "bench": "gp",
                "n_events": n,
                "method": method,
                "call": attempt,
                "observations": int(fit.z.shape[0]),
                "compression_bias": fit.compression_bias,
                "train_s": round(t_train, 2),
                "predict_s": round(t_pred, 2),
                "total_s": round(t_train + t_pred, 2),
                "z_10pct": round(gp.depth_of_precision(h, z_from=float(np.min(z))), 4),
                "peak_rss_mb": round(peak_rss_mb(), 1),
            }
            if method == "dense":
                dense[n] = h
            elif n in dense:
                zz = np.asarray(h.z)
                inside = (zz >= np.min(z)) & (zz <= np.max(z))
                ratio = np.asarray(h.sigma / h.H)[inside] / np.asarray(dense[n].sigma / dense[n].H)[inside]
                rec["max_rel_diff_sigma_H_vs_dense"] = float(np.max(np.abs(ratio - 1)))
                rec["depth_diff_vs_dense"] = abs(
                    rec["z_10pct"] - gp.depth_of_precision(dense[n], z_from=float(np.min(z)))
                )
            emit(rec)

if args.dense_per_eval:
    z, d, s = sets[10_000] if 10_000 in sets else synthetic(10_000)
    scale = float(np.max(np.abs(d)))
    zs, ys, ss = (jnp.asarray(a) for a in (z, d / scale, s / scale))

    @jax.jit
    def nll_and_grad(p):
        return jax.value_and_grad(
            lambda q: -gp._build(q[0], q[1], zs, ss, "squared_exponential", False).log_probability(ys)
        )(p)

    p0 = jnp.array([-0.65, 1.28])
    jax.block_until_ready(nll_and_grad(p0))
    t0 = time.perf_counter()
    jax.block_until_ready(nll_and_grad(p0))
    emit(
        {
            "bench": "gp_dense_per_eval",
            "n_events": 10_000,
            "nll_and_grad_s": round(time.perf_counter() - t0, 2),
        }
    )
