"""First calls on values, from a fresh process: an antenna pattern, a noise curve, a
waveform, an SFR and a forecast's population sample, as a user exploring in a notebook
makes them.

Reports each call's time (compilation included) and the number of XLA programs it
compiled (JAX's "/jax/core/compile/backend_compile_duration" monitoring events); the
antenna pattern with new detector angles and time and the strain of a new event come
again after their first calls (nothing to compile).

Usage: python benchmarks/bench_eager.py
"""

import sys
import time

import equinox as eqx
import jax
import numpy as np

jax.config.update("jax_enable_x64", True)

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from _common import compile_log, emit

import jaxsiren as js
from jaxsiren.gw.psd import psd
from jaxsiren.sirens.population import HopkinsSFR

compiles = compile_log()

det = js.network("ET").detectors[0]
event = js.SourceParams(mc=1.4, eta=0.25, dl=400.0, theta=1.0, phi=2.0, psi=0.3, v=0.9, tc=600.0)
freqs = np.geomspace(2.0, 2000.0, 500)
theta, phi, psi = np.linspace(0.1, 3.0, 100), np.linspace(0.0, 6.0, 100), np.linspace(0.0, 3.0, 100)
calls = {
    "antenna_pattern_100": lambda: js.antenna_pattern(det, theta, phi, psi, 600.0),
    "antenna_pattern_new_angles": lambda: js.antenna_pattern(
        eqx.tree_at(lambda d: d.gamma, det, 0.4), theta, phi, psi, 900.0
    ),
    "psd_500": lambda: psd(det.noise, freqs),
    "strain_500": lambda: js.strain(event, det, freqs),
    "strain_new_event": lambda: js.strain(eqx.tree_at(lambda e: e.dl, event, 900.0), det, freqs),
    "hopkins_sfr_200": lambda: HopkinsSFR()(np.linspace(0.0, 8.0, 200)),
    "population_sample_256": lambda: js.population_sample(js.preset("A"), jax.random.key(0), 256).dl_jacobian,
}
record = {"bench": "eager_first_calls"}
for name, call in calls.items():
    before = len(compiles)
    t0 = time.perf_counter()
    jax.block_until_ready(call())
    record[f"{name}_s"] = round(time.perf_counter() - t0, 3)
    record[f"{name}_programs"] = len(compiles) - before
emit(record)
