"""Jet calibration on the observed short-GRB sky: seconds per `calibrate` call for each jet
family, cold (the first call compiles the residuals and their Jacobian) and warm (another
BNS fraction, the same programs), with the fit's R0 and chi^2.

Usage: python benchmarks/bench_calibration.py
"""

import sys
import time

import jax

jax.config.update("jax_enable_x64", True)

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from _common import emit

from jaxsiren.analysis.calibration import FAMILIES, calibrate

for family in sorted(FAMILIES):
    times, fits = [], []
    for fraction in (0.8, 0.7):  # the second call reuses the compiled programs
        t0 = time.perf_counter()
        fits.append(calibrate(family, bns_fraction=fraction))
        times.append(time.perf_counter() - t0)
    emit({"bench": "calibrate", "family": family, "cold_s": round(times[0], 1), "warm_s": round(times[1], 1),
          "local_rate": round(fits[0].local_rate, 1), "chi2": round(fits[0].chi2, 2), "dof": fits[0].dof,
          "local_rate_at_0.7": round(fits[1].local_rate, 1)})  # fmt: skip
