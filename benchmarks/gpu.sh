#!/usr/bin/env bash
# SNR, (d_L, v) Fisher + d_L error, and design-forecast throughput on a GPU, 10^4 to 10^6
# events (ET+CE, Earth rotation on, float64), after compilation; prints the device, the
# versions and one JSON line per measurement.
#
# Needs a Python environment where jaxsiren is installed and JAX sees a GPU, e.g.
#   python3 -m venv .venv && . .venv/bin/activate && pip install -e . "jax[cuda12]"
# Usage: bash benchmarks/gpu.sh [max_events]      (default 1000000)
# (GPU_SH_ANY_DEVICE=1 bash benchmarks/gpu.sh 10000 checks the script itself on a CPU.)
set -euo pipefail
cd "$(dirname "$0")/.."
MAX_EVENTS="${1:-1000000}"
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader 2>/dev/null || echo "nvidia-smi: not found"
python - "$MAX_EVENTS" <<'PY'
import os, sys, time
import jax
jax.config.update("jax_enable_x64", True)
import equinox as eqx
import numpy as np
sys.path.insert(0, "benchmarks")
from _common import emit
from _events import bns_batch
import jaxsiren as js
from jaxsiren.study.config import preset
from jaxsiren.study.design import Design, forecast, population_sample

dev = jax.devices()[0]
print(f"device: {dev.device_kind} ({dev.platform}, {len(jax.devices())} device(s)); jax {jax.__version__}; "
      f"jaxsiren {js.__version__}", flush=True)
if dev.platform != "gpu" and not os.environ.get("GPU_SH_ANY_DEVICE"):
    sys.exit("gpu.sh: JAX sees no GPU (install jax[cuda12] where a GPU is present)")
max_events = int(sys.argv[1])
net, prior = js.network("ET+CE"), js.FaceOnPrior(0.05)
sizes = [n for n in (10_000, 100_000, 1_000_000) if n <= max_events]
for chunk in (256, 4096):
    for n in sizes:
        ev = jax.tree.map(np.asarray, bns_batch(n))
        for label, run in (
            ("snr", lambda: js.snr(ev, net, chunk_size=chunk)),
            ("dl_v_fisher_and_error", lambda: js.distance_error(
                js.fisher_matrix(ev, net, chunk_size=chunk), ev.dl, ev.v, prior, chunk_size=chunk).sigma),
        ):
            jax.block_until_ready(run())  # compiles (once per chunk length)
            t0 = time.perf_counter(); jax.block_until_ready(run()); s = time.perf_counter() - t0
            emit({"bench": "gpu", "quantity": label, "n_events": n, "chunk": chunk, "run_s": round(s, 3),
                  "events_per_s": round(n / s)})
cfg = preset("B")
design = Design.from_config(cfg)
for n in [n for n in (10_000, 100_000) if n <= max_events]:
    sample = population_sample(cfg, jax.random.key(0), n)
    f = lambda: forecast(design, sample).sigma_H0_over_H0
    jax.block_until_ready(f())
    t0 = time.perf_counter(); jax.block_until_ready(f()); s = time.perf_counter() - t0
    emit({"bench": "gpu", "quantity": "forecast", "n_sources": n, "run_s": round(s, 3), "sources_per_s": round(n / s)})
    grad = jax.jit(jax.grad(lambda sv: forecast(eqx.tree_at(lambda d: d.sigma_v, design, sv), sample).sigma_H0_over_H0))
    jax.block_until_ready(grad(0.05))
    t0 = time.perf_counter(); jax.block_until_ready(grad(0.05)); s = time.perf_counter() - t0
    emit({"bench": "gpu", "quantity": "forecast_gradient", "n_sources": n, "run_s": round(s, 3)})
PY
