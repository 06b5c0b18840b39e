"""Interactive use: ten `fisher_matrix` calls on batches of 900-1,100 events, then five on
networks that differ only in one detector's arm angle (ET+CE, Earth rotation on).

Reports the time of the first call (compilation included), the total of the other 14 calls
and the number of XLA compilations they triggered (counted from JAX's own
"/jax/core/compile/backend_compile_duration" monitoring events).

Usage: python benchmarks/bench_interactive.py
"""

import sys
import time

import equinox as eqx
import jax
import numpy as np

jax.config.update("jax_enable_x64", True)

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from _common import compile_log, emit
from _events import bns_batch

import jaxsiren as js

compiles = compile_log()

net = js.network("ET+CE")
# Host arrays: slicing them compiles nothing, so only the library's compilations count.
pool = jax.tree.map(np.asarray, bns_batch(1100, seed=3))
sizes = (1000, 1001, 1002, 900, 1100, 950, 1050, 999, 1003, 1007)


def batch(n):
    return jax.tree.map(lambda x: x[:n], pool)


t0 = time.perf_counter()
jax.block_until_ready(js.fisher_matrix(batch(sizes[0]), net))
first_s = time.perf_counter() - t0
n_first = len(compiles)

t0 = time.perf_counter()
for n in sizes[1:]:
    jax.block_until_ready(js.fisher_matrix(batch(n), net))
sizes_s = time.perf_counter() - t0
n_sizes = len(compiles) - n_first

ev = batch(1000)
t0 = time.perf_counter()
for gamma in (0.1, 0.4, 0.7, 1.0, 1.3):
    rotated = eqx.tree_at(lambda nw: nw.detectors[4].gamma, net, gamma)
    jax.block_until_ready(js.fisher_matrix(ev, rotated))
angles_s = time.perf_counter() - t0
n_angles = len(compiles) - n_first - n_sizes

emit(
    {
        "bench": "interactive",
        "network": "ET+CE",
        "first_call_s": round(first_s, 3),
        "compiles_first_call": n_first,
        "nine_sizes_s": round(sizes_s, 3),
        "compiles_nine_sizes": n_sizes,
        "five_angles_s": round(angles_s, 3),
        "compiles_five_angles": n_angles,
        "total_after_first_s": round(sizes_s + angles_s, 3),
    }
)
