"""Convergence study of the SNR quadrature, Earth rotation on: which rule, how many nodes.

For BNS (1.33+1.33 Msun source frame, random sky/psi/v/tc) at z = 0.01 ... 10 on ET+CE,
the per-detector SNR of each rule and node count is compared with a 10^5-node Simpson
reference. Prints one JSON line per (rule, n_freq): max relative error and the time per
1,000 events. Usage: python benchmarks/bench_snr_convergence.py [--small]
"""

import argparse
import sys

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp
import numpy as np

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from _common import emit, timed

import jaxsiren as js

parser = argparse.ArgumentParser()
parser.add_argument("--small", action="store_true")
args = parser.parse_args()

cosmo = js.FlatLambdaCDM(H0=67.8, Om=0.308)
z = jnp.array([0.01, 0.1, 0.5, 1.0, 2.0, 5.0, 10.0])
rng = np.random.default_rng(1)
n_sky = 4 if args.small else 24
zz = jnp.repeat(z, n_sky)
n = zz.size
eta = 0.25
ev = js.SourceParams(
    mc=2.66 * eta**0.6 * (1 + zz),
    eta=jnp.full(n, eta),
    dl=js.luminosity_distance(cosmo, zz),
    theta=jnp.arccos(rng.uniform(-1, 1, n)),
    phi=rng.uniform(0, 2 * np.pi, n),
    psi=rng.uniform(0, np.pi, n),
    v=rng.uniform(0.5, 1.0, n),
    tc=rng.uniform(0, js.constants.SIDEREAL_DAY_S, n),
    phic=jnp.zeros(n),
)
ref_net = js.network("ET+CE", n_freq=100_001, rule="simpson")
ref = js.snr(ev, ref_net, per_detector=True, chunk_size=4)

counts = (101, 201) if args.small else (51, 101, 201, 401, 801, 1601, 3201)
for rule in js.network_module.RULES:
    for nf in counts:
        net = js.network("ET+CE", n_freq=nf, rule=rule)
        rho = js.snr(ev, net, per_detector=True)
        err = jnp.abs(rho / ref - 1.0)
        batch = js.SourceParams(
            **{k: jnp.resize(getattr(ev, k), 1000) for k in js.SOURCE_FIELDS if getattr(ev, k) is not None}
        )
        compile_s, run_s, _ = timed(lambda b, net=net: js.snr(b, net), batch)
        emit(
            {
                "bench": "snr_convergence",
                "rule": rule,
                "n_freq": nf,
                "max_rel_err": float(jnp.max(err)),
                "max_rel_err_by_z": [float(e) for e in jnp.max(err.reshape(len(z), n_sky, -1), axis=(1, 2))],
                "s_per_1000_events": run_s,
            }
        )
