"""GP H(z) reconstruction: time to train (4 starts) and to predict d_L, d_L' and H on a
200-point grid, for 1,000 events (catalog A) and for 10,000 synthetic events.

At 10^4 events a dense GP costs O(N^3) per likelihood evaluation; with ``--per-eval`` the
10^4 case times one marginal likelihood with its gradient (what each BFGS step needs)
and one prediction instead of the whole training.

Usage: python benchmarks/bench_gp.py [--small] [--per-eval]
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
parser.add_argument(
    "--per-eval", action="store_true", help="10^4: one likelihood+gradient, not a full training"
)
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

if args.per_eval and 10_000 in sets:
    z, d, s = sets.pop(10_000)
    fit1 = gp.fit_gp(cat.z, cat.d_obs, cat.sigma_tot, n_starts=1)
    zs, ys, ss = (jnp.asarray(a) for a in (z, d / np.max(np.abs(d)), s / np.max(np.abs(d))))

    @jax.jit
    def nll_and_grad(p):
        return jax.value_and_grad(
            lambda q: -gp._build(q[0], q[1], zs, ss, "squared_exponential", False).log_probability(ys)
        )(p)

    p0 = jnp.array([float(fit1.log_amp), float(fit1.log_scale)])
    jax.block_until_ready(nll_and_grad(p0))
    t0 = time.perf_counter()
    jax.block_until_ready(nll_and_grad(p0))
    t_eval = time.perf_counter() - t0
    fit10 = gp.GPFit(z=zs, y=ys, sigma=ss, scale=float(np.max(np.abs(d))), log_amp=p0[0], log_scale=p0[1],
                     starts=np.zeros((1, 3)), kernel="squared_exponential")  # fmt: skip
    grid = jnp.linspace(0.0, float(np.max(z)), 200)
    jax.block_until_ready(gp.reconstruct(fit10, grid).cov)
    t0 = time.perf_counter()
    jax.block_until_ready(gp.hubble_from_distances(gp.reconstruct(fit10, grid)).sigma)
    t_pred = time.perf_counter() - t0
    emit(
        {
            "bench": "gp_per_eval",
            "n_events": 10_000,
            "nll_and_grad_s": round(t_eval, 2),
            "predict_s": round(t_pred, 2),
            "peak_rss_mb": round(peak_rss_mb(), 1),
        }
    )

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
