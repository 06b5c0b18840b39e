"""Wall time of the paper's four catalogs A-D (1,000 events each, with their Fisher errors),
after compilation; and their statistics beside the paper's.

Usage: python benchmarks/bench_catalog.py [--small] [--seeds N]
"""

import argparse
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)

sys.path.insert(0, __file__.rsplit("/", 1)[0])
import numpy as np
from _common import emit

from jaxsiren.study import config, pipeline

parser = argparse.ArgumentParser()
parser.add_argument("--small", action="store_true", help="100 events per catalog")
parser.add_argument("--seeds", type=int, default=1, help="repeat with seeds 0..N-1 for the scatter")
args = parser.parse_args()

n = 100 if args.small else 1000
cfgs = {k: config.preset(k).replace(n_events=n) for k in "ABCD"}
# Warm-up: compile every shape once (the catalogs' own shapes), not timed.
t0 = time.perf_counter()
for cfg in cfgs.values():
    pipeline.simulate(cfg)
warm = time.perf_counter() - t0

per_seed = []
for seed in range(args.seeds):
    times, cats = {}, {}
    for k, cfg in cfgs.items():
        t0 = time.perf_counter()
        cats[k] = pipeline.simulate(cfg.replace(seed=seed))
        times[k] = time.perf_counter() - t0
    per_seed.append(cats)
    emit(
        {
            "bench": "catalog",
            "n_events": n,
            "seed": seed,
            "first_run_incl_compile_s": round(warm, 2),
            "wall_s": {k: round(v, 3) for k, v in times.items()},
            "total_s": round(sum(times.values()), 3),
            "acceptance": {k: round(c.acceptance_rate, 4) for k, c in cats.items()},
            "snr_mean_std": {k: [round(x, 3) for x in c.snr_stats()] for k, c in cats.items()},
        }
    )
print(pipeline.markdown_table(pipeline.compare_catalog_statistics(per_seed[0])))
if args.seeds > 1:
    for k in "ABCD":
        acc = np.array([c[k].acceptance_rate for c in per_seed])
        snr = np.array([c[k].snr_stats() for c in per_seed])
        print(
            f"{k}: acceptance {acc.mean():.4f} +- {acc.std(ddof=1):.4f} (seed-to-seed), "
            f"SNR mean {snr[:, 0].mean():.2f} +- {snr[:, 0].std(ddof=1):.2f}, "
            f"SNR std {snr[:, 1].mean():.2f} +- {snr[:, 1].std(ddof=1):.2f}"
        )
