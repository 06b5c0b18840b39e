"""Fisher throughput: events/s for the (d_L, v) block and the full 9x9 matrix, ET and ET+CE,
batch sizes 1, 100 and 10^4 (Earth rotation on), compile time apart; peak memory of a
10^5-event (d_L, v) batch on ET+CE (in its own process, with --memory). --steady: the
ET+CE steady state alone, best of 3 (SNR and (d_L, v) at 10^4 events, full 9x9 at 10^3),
short enough to alternate with an older checkout (PYTHONPATH=that/checkout) in one session.

Usage: python benchmarks/bench_fisher.py [--small | --memory | --steady]
"""

import argparse
import importlib
import sys

import jax
import numpy as np

jax.config.update("jax_enable_x64", True)

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from _common import emit, peak_rss_mb, timed
from _events import bns_batch

import jaxsiren as js

fisher = importlib.import_module("jaxsiren.gw.fisher")

parser = argparse.ArgumentParser()
parser.add_argument("--small", action="store_true")
parser.add_argument("--memory", action="store_true", help="only the 10^5-event peak-memory run")
parser.add_argument("--steady", action="store_true", help="only the ET+CE steady state, best of 3")
args = parser.parse_args()

if args.steady:
    net = js.network("ET+CE")
    ev = bns_batch(10_000)
    cases = (
        ("snr", 10_000, lambda e: js.snr(e, net)),
        ("dl_v", 10_000, lambda e: js.fisher_matrix(e, net)),
        ("full_9x9", 1_000, lambda e: js.fisher_matrix(e, net, fisher.ALL_PARAMETERS)),
    )
    for label, n, run in cases:
        batch = jax.tree.map(lambda x, n=n: np.asarray(x)[:n], ev)
        _, run_s, _ = timed(run, batch, repeat=3)
        emit(
            {
                "bench": "steady",
                "network": "ET+CE",
                "quantity": label,
                "n_events": n,
                "run_s": run_s,
                "events_per_s": round(n / run_s),
            }
        )

sizes = () if args.memory or args.steady else (1, 100) if args.small else (1, 100, 10_000)
for name in ("ET", "ET+CE") if sizes else ():
    net = js.network(name)
    for label, wrt in (("dl_v", fisher.PAPER_PARAMETERS), ("full_9x9", fisher.ALL_PARAMETERS)):
        for n in sizes:
            ev = bns_batch(n)
            run = lambda e, net=net, wrt=wrt: js.fisher_matrix(e, net, wrt)  # noqa: E731
            compile_s, run_s, _ = timed(run, ev, repeat=2)
            emit(
                {
                    "bench": "fisher",
                    "network": name,
                    "parameters": label,
                    "n_events": n,
                    "compile_s": round(compile_s, 3),
                    "run_s": run_s,
                    "events_per_s": n / run_s,
                }
            )

if args.memory:
    net = js.network("ET+CE")
    ev = bns_batch(100_000)
    before = peak_rss_mb()
    compile_s, run_s, fim = timed(lambda e: js.fisher_matrix(e, net), ev, repeat=1)
    emit(
        {
            "bench": "fisher_memory",
            "network": "ET+CE",
            "parameters": "dl_v",
            "n_events": 100_000,
            "run_s": run_s,
            "events_per_s": 100_000 / run_s,
            "peak_rss_mb_before": round(before, 1),
            "peak_rss_mb_after": round(peak_rss_mb(), 1),
        }
    )
