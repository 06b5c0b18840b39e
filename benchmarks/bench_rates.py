"""Joint GW + GRB rates: seconds per `joint_rates` call (ET+CE, power-law jet, Fermi-GBM) at
8,192 and 32,768 sources, compile apart, without and with the host step (1,024 resampled
joint events, each with its 9x9 Fisher for the GW sky area); and the draw rate of a
GRB-selected catalog (sources drawn per second, 20 detected events of B-jet-gbm).

Usage: python benchmarks/bench_rates.py
"""

import sys
import time

import jax

jax.config.update("jax_enable_x64", True)

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from _common import emit

import jaxsiren as js
from jaxsiren.sirens import counterpart
from jaxsiren.sirens.host import HostModel
from jaxsiren.study import pipeline

cosmo, pop, net = js.FlatLambdaCDM(H0=67.8, Om=0.308), js.Population(), js.network("ET+CE")
name = "power-law-salafia2023"
jet, gbm = counterpart.jet(name), counterpart.instrument("Fermi-GBM")
for host in (None, HostModel()):
    for n in (8192, 32768):
        times = []
        for seed in range(2):  # the first call compiles; the second is the steady state
            t0 = time.perf_counter()
            r = js.joint_rates(jax.random.key(seed), network=net, snr_threshold=12.0, jet=jet, instrument=gbm,
                               cosmo=cosmo, population=pop, local_rate=counterpart.JET_LOCAL_RATES[name],
                               n_sources=n, host=host)  # fmt: skip
            times.append(time.perf_counter() - t0)
        emit({"bench": "joint_rates", "network": "ET+CE", "n_sources": n, "host_step": host is not None,
              "first_call_s": round(times[0], 2), "run_s": round(times[1], 2),
              "joint_rate_per_yr": round(r.joint_rate_per_yr, 2),
              "host_rate_per_yr": round(r.host_rate_per_yr, 2)})  # fmt: skip

cfg = js.preset("B-jet-gbm").replace(n_events=20)
t0 = time.perf_counter()
cat = pipeline.simulate(cfg)
wall = time.perf_counter() - t0
emit({"bench": "grb_catalog", "preset": "B-jet-gbm", "n_events": len(cat), "n_drawn": cat.n_drawn,
      "wall_s": round(wall, 1), "drawn_per_s": round(cat.n_drawn / wall)})  # fmt: skip
