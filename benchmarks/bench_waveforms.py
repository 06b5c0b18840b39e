"""Events per second for each waveform (`jaxsiren.WAVEFORMS`) on ET+CE, Earth rotation on:
the network SNR of 2,048 BNS, and the full Fisher matrix over the waveform's parameters
(the paper's nine, plus the spins and tides it reads: 9, 11 or 13) of 256 BNS; compile
(first call less the best of 2) apart. The BNS carry small aligned spins (|chi| <= 0.05)
and Lambda = 400 for the waveforms that read them.

Usage: python benchmarks/bench_waveforms.py [--waveforms TaylorF2,IMRPhenomD]
"""

import argparse
import sys

import jax
import numpy as np

jax.config.update("jax_enable_x64", True)

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from _common import emit, timed
from _events import bns_batch

import jaxsiren as js

parser = argparse.ArgumentParser()
parser.add_argument("--waveforms", default=",".join(js.WAVEFORMS))
parser.add_argument("--snr-events", type=int, default=2048)
parser.add_argument("--fisher-events", type=int, default=256)
args = parser.parse_args()

rng = np.random.default_rng(1)
base = bns_batch(args.snr_events)
n = args.snr_events
spun = js.SourceParams(
    **{k: getattr(base, k) for k in js.SOURCE_FIELDS if getattr(base, k) is not None},
    chi1=rng.uniform(-0.05, 0.05, n),
    chi2=rng.uniform(-0.05, 0.05, n),
    lambda1=np.full(n, 400.0),
    lambda2=np.full(n, 400.0),
)
for name in args.waveforms.split(","):
    net = js.network("ET+CE", waveform=name)
    wrt = js.waveform_parameters(net)
    reads = set(js.approximant(name).reads)
    ev = js.SourceParams(
        **{
            k: getattr(spun, k)
            for k in js.SOURCE_FIELDS
            if k not in {"chi1", "chi2", "lambda1", "lambda2"} - reads
        }
    )
    few = jax.tree.map(lambda x: np.asarray(x)[: args.fisher_events], ev)
    snr_compile, snr_s, rho = timed(lambda e, net=net: js.snr(e, net), ev, repeat=2)
    fim_compile, fim_s, fim = timed(lambda e, net=net, wrt=wrt: js.fisher_matrix(e, net, wrt), few, repeat=2)
    emit(
        {
            "waveform": name,
            "network": "ET+CE",
            "snr_events_per_s": round(args.snr_events / snr_s),
            "snr_compile_s": round(snr_compile, 1),
            "fisher_parameters": len(wrt),
            "fisher_events_per_s": round(args.fisher_events / fim_s, 1),
            "fisher_compile_s": round(fim_compile, 1),
            "median_snr": float(np.median(np.asarray(rho))),
            "finite": bool(np.all(np.isfinite(np.asarray(fim)))),
        }
    )
