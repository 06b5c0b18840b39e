"""The waveform as a choice: the same BNS seen with the paper's TaylorF2 and with ripple's
IMRPhenomD_NRTidalv2 (aligned spins and tides), their SNRs and their d_L errors from the
full Fisher matrix marginalised onto (d_L, v), the sky known from the counterpart and
Gaussian priors of 0.05 on the spins (the LVK low-spin prior).

Usage: python examples/06_waveform_choice.py [--small] [--out DIR]
"""

import argparse
import json
import pathlib

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp
import numpy as np

import jaxsiren as js

parser = argparse.ArgumentParser()
parser.add_argument("--small", action="store_true")
parser.add_argument("--out", default="jaxsiren-results")
args = parser.parse_args()
out = pathlib.Path(args.out)
out.mkdir(parents=True, exist_ok=True)

cosmo = js.FlatLambdaCDM(H0=67.8, Om=0.308)
z = jnp.linspace(0.05, 1.0, 3 if args.small else 20)
n = z.shape[0]
ev = js.SourceParams(
    mc=1.19 * (1 + z), eta=0.2496, dl=js.luminosity_distance(cosmo, z), theta=1.0, phi=2.0,
    psi=0.3, v=0.9, tc=3600.0, chi1=np.full(n, 0.02), chi2=np.full(n, -0.01),
    lambda1=np.full(n, 180.0), lambda2=np.full(n, 210.0),
)  # fmt: skip
# --small: one ET interferometer on a coarse grid, so the example compiles in seconds.
detectors = js.et_triangle()[:1] if args.small else "ET+CE"
grid = {"n_freq": 61} if args.small else {}
rows = {}
for name in ("TaylorF2", "IMRPhenomD_NRTidalv2"):
    net = js.network(detectors, waveform=name, **grid)
    wrt = js.waveform_parameters(net)  # the nine, then the spins and tides the waveform reads
    prior = {"theta": 0.0, "phi": 0.0, **{p: 0.05 for p in ("chi1", "chi2") if p in wrt}}
    block = js.marginal_fisher(js.fisher_matrix(ev, net, wrt), wrt, keep=("dl", "v"), prior=prior)
    err = js.distance_error(block.fim, ev.dl, ev.v, js.FaceOnPrior(0.05))
    rows[name] = {"parameters": list(wrt), "snr": np.asarray(js.snr(ev, net)).tolist(),
                  "sigma_dl_over_dl": np.asarray(err.sigma / ev.dl).tolist()}  # fmt: skip
    snr, sig = (np.round(rows[name][k], d) for k, d in (("snr", 1), ("sigma_dl_over_dl", 4)))
    print(f"{name}: SNR {snr}, sigma_dL/dL {sig}")
path = out / "waveform_choice.json"
path.write_text(json.dumps({"z": np.asarray(z).tolist(), **rows}, indent=1))
print("wrote", path)
