"""10^6 events in bounded memory: the (d_L, v) Fisher block and the d_L error (posterior
method, the paper's sigma_v = 0.05 prior) of every event on ET+CE, in parts of 10^5
events drawn one part at a time, so memory is that of one part. Reports wall time after
compilation (a 10^3-event warm-up compiles the 256-event chunk programs), events/s and
peak RSS of this process. With --full-9x9, the full 9x9 Fisher of 200 events and of
2,000 events (peak RSS in its own process: run it alone).

Usage: python benchmarks/bench_million.py [--events N] [--full-9x9]
"""

import argparse
import sys
import time

import jax
import numpy as np

jax.config.update("jax_enable_x64", True)

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from _common import emit, peak_rss_mb
from _events import bns_batch

import jaxsiren as js
from jaxsiren.gw.fisher import ALL_PARAMETERS

parser = argparse.ArgumentParser()
parser.add_argument("--events", type=int, default=1_000_000)
parser.add_argument("--part", type=int, default=100_000)
parser.add_argument("--full-9x9", action="store_true")
args = parser.parse_args()

net = js.network("ET+CE")
prior = js.FaceOnPrior(0.05)

if args.full_9x9:
    for n in (200, 2000):
        ev = jax.tree.map(np.asarray, bns_batch(n, seed=1))
        t0 = time.perf_counter()
        fim = np.asarray(js.fisher_matrix(ev, net, ALL_PARAMETERS))
        first = round(time.perf_counter() - t0, 2)
        emit({"bench": "full_9x9", "network": "ET+CE", "n_events": n, "first_call_s": first,
              "peak_rss_mb": round(peak_rss_mb(), 1), "finite": bool(np.isfinite(fim).all())})  # fmt: skip
    sys.exit()


def part(seed, n):
    ev = jax.tree.map(np.asarray, bns_batch(n, seed=seed))
    fim = js.fisher_matrix(ev, net)
    err = js.distance_error(fim, ev.dl, ev.v, prior)
    return np.asarray(err.sigma) / ev.dl


t0 = time.perf_counter()
part(10_000, 1000)
compile_s = time.perf_counter() - t0
rss_after_compile = peak_rss_mb()
t0 = time.perf_counter()
done, worst = 0, 0.0
while done < args.events:
    n = min(args.part, args.events - done)
    worst = max(worst, float(np.max(part(done // args.part, n))))
    done += n
    print(
        f"{done:>9,} events, {time.perf_counter() - t0:7.1f} s, peak RSS {peak_rss_mb():6.0f} MB",
        file=sys.stderr,
    )
wall = time.perf_counter() - t0
emit(
    {
        "bench": "million",
        "network": "ET+CE",
        "n_events": done,
        "part": args.part,
        "compile_and_warmup_s": round(compile_s, 1),
        "wall_s_after_compile": round(wall, 1),
        "events_per_s": round(done / wall),
        "peak_rss_mb_after_compile": round(rss_after_compile, 1),
        "peak_rss_mb": round(peak_rss_mb(), 1),
        "max_sigma_dl_over_dl": worst,
    }
)
