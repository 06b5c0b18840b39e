"""SNR throughput: events/s for 1, 100 and 10^4 BNS on ET and ET+CE, compile time apart.

Usage: python benchmarks/bench_snr.py [--small]
"""

import argparse
import sys

import jax

jax.config.update("jax_enable_x64", True)

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from _common import emit, peak_rss_mb, timed
from _events import bns_batch

import jaxsiren as js

parser = argparse.ArgumentParser()
parser.add_argument("--small", action="store_true")
args = parser.parse_args()

sizes = (1, 100) if args.small else (1, 100, 10_000)
for name in ("ET", "ET+CE"):
    net = js.network(name)
    for n in sizes:
        ev = bns_batch(n)
        compile_s, run_s, _ = timed(lambda e, net=net: js.snr(e, net), ev)
        emit(
            {
                "bench": "snr",
                "network": name,
                "n_events": n,
                "n_freq": net.n_freq,
                "compile_s": round(compile_s, 3),
                "run_s": run_s,
                "events_per_s": n / run_s,
                "peak_rss_mb": round(peak_rss_mb(), 1),
            }
        )
