"""Differentiable design: forward and value-and-grad time of `forecast` (sigma(H0)/H0) for
10^3 and 10^4 sources on ET+CE (configuration A, Earth rotation on, default grid), compile
time apart, and the grad/forward cost ratio.

Usage: python benchmarks/bench_design.py [--small]
"""

import argparse
import sys

import jax

jax.config.update("jax_enable_x64", True)

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from _common import emit, peak_rss_mb, timed

import jaxsiren as js

parser = argparse.ArgumentParser()
parser.add_argument("--small", action="store_true")
args = parser.parse_args()

cfg = js.preset("A")
design = js.Design.from_config(cfg)
fwd = lambda d, s: js.forecast(d, s).sigma_H0_over_H0  # noqa: E731
vg = jax.value_and_grad(fwd)
for n in (256,) if args.small else (1_000, 10_000):
    sample = js.population_sample(cfg, jax.random.key(0), n)
    c_fwd, t_fwd, _ = timed(fwd, design, sample, repeat=2)
    c_vg, t_vg, (value, _) = timed(vg, design, sample, repeat=2)
    emit(
        {
            "bench": "design",
            "network": "ET+CE",
            "n_sources": n,
            "sigma_H0_over_H0": float(value),
            "forward_compile_s": round(c_fwd, 2),
            "forward_s": round(t_fwd, 3),
            "value_and_grad_compile_s": round(c_vg, 2),
            "value_and_grad_s": round(t_vg, 3),
            "grad_over_forward": round(t_vg / t_fwd, 2),
            "peak_rss_mb": round(peak_rss_mb(), 1),
        }
    )
