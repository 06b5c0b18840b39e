"""The likelihood-level check of the Fisher errors (issue 38 part 3): 20 BNS on ET+CE
spanning SNR 8-100 and iota 5-88 deg, each sampled with NUTS on the full zero-noise
likelihood (all nine parameters, relative binning; `jaxsiren.analysis.fisher_check`),
against the Fisher error (the marginalised block, the paper's "posterior" method) and the
exact (d_L, v) posterior of the same block. Flat prior in v (GW alone: where the Gaussian
fails), d_L prior ~ d_L^2 up to 4x the true distance.

Usage: python benchmarks/bench_posterior.py [--small] [--out FILE.md]
"""

import argparse
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)

sys.path.insert(0, __file__.rsplit("/", 1)[0])
import numpy as np
from _common import emit

import jaxsiren as js
from jaxsiren.sirens.exact_posterior import DistancePrior
from jaxsiren.study.validate import as_dict, render

parser = argparse.ArgumentParser()
parser.add_argument("--small", action="store_true", help="4 events, short chains")
parser.add_argument("--out", help="also write the markdown table here")
args = parser.parse_args()
net = js.network("ET+CE")
iotas = (5.0, 30.0, 50.0, 70.0, 88.0)
snrs = (8.0, 15.0, 35.0, 100.0)
grid = [(i, r) for r in snrs for i in iotas]
if args.small:
    grid = [(30.0, 15.0), (70.0, 35.0), (5.0, 100.0), (88.0, 8.0)]
nuts = {"n_warmup": 150, "n_samples": 200} if args.small else {"n_warmup": 400, "n_samples": 600}
rows = []
t0 = time.perf_counter()
for k, (iota, rho) in enumerate(grid):
    base = js.SourceParams(mc=1.5, eta=0.24, dl=1000.0, theta=1.0, phi=2.0, psi=0.7,
                           v=float(np.cos(np.radians(iota))), tc=100.0, phic=1.0)  # fmt: skip
    dl = 1000.0 * float(js.snr(base, net)) / rho  # SNR ~ 1/d_L at fixed detector-frame masses
    ev = js.SourceParams(mc=1.5, eta=0.24, dl=dl, theta=1.0, phi=2.0, psi=0.7,
                         v=float(np.cos(np.radians(iota))), tc=100.0, phic=1.0)  # fmt: skip
    t = time.perf_counter()
    c = js.check_event(jax.random.key(k), ev, net, js.FlatPrior(), DistancePrior.euclidean(4 * dl), **nuts)
    rows.append(c)
    emit(
        {"bench": "fisher_check", "iota_deg": iota, **as_dict(c), "wall_s": round(time.perf_counter() - t, 1)}
    )
table = "\n".join(render(rows))
print(table)
print(f"{len(rows)} events in {time.perf_counter() - t0:.0f} s")
if args.out:
    with open(args.out, "w") as f:
        f.write(table + "\n")
