"""A Fisher forecast for a network you define: ET plus one CE in the USA only, with your own
noise curve file for CE (here the shipped CE2-40-CBO, read back from a temporary file),
and the full 9x9 Fisher matrix of one event next to the paper's (d_L, v) block.

Usage: python examples/03_custom_network.py [--small] [--out DIR]
"""

import argparse
import math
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

# Your own two-column ASD file (f [Hz], ASD [1/sqrt(Hz)]) becomes a noise curve.
ce = js.noise_curve("CE2-40-CBO")
path = out / "my_ce_asd.txt"
np.savetxt(path, np.column_stack([np.exp(ce.log_f), np.exp(0.5 * ce.log_psd)]))
my_curve = js.load_noise_curve(path, kind="asd", name="my-CE")
my_ce = js.Detector(
    "CE-Idaho", longitude=-1.969174, latitude=0.764918, gamma=0.0, zeta=math.pi / 2, noise=my_curve
)
net = js.network(js.et_triangle() + (my_ce,))

cosmo = js.FlatLambdaCDM(H0=67.8, Om=0.308)
z = jnp.linspace(0.2, 3.0, 4 if args.small else 50)
ev = js.SourceParams(
    mc=1.19 * (1 + z),
    eta=0.249,
    dl=js.luminosity_distance(cosmo, z),
    theta=1.0,
    phi=2.0,
    psi=0.3,
    v=0.98,
    tc=7200.0,
)
fim = js.fisher_matrix(ev, net)  # (N, 2, 2) over (d_L, v), Earth rotating
err = js.distance_error(fim, ev.dl, ev.v, js.FaceOnPrior(0.05))
print(f"network {net.name}: SNR {np.round(js.snr(ev, net)[:4], 1)}")
print("sigma_dL/dL with the face-on prior:", np.round(err.sigma[:4] / ev.dl[:4], 4))
one = jax.tree.map(lambda x: jnp.ravel(jnp.asarray(x))[0], ev)
full = js.fisher_matrix(one, net, wrt=("tc", "phic", "ln_mc", "eta", "theta", "phi", "psi", "iota", "ln_dl"))
inv = js.invert_fisher(full)
print(f"9x9 Fisher of the first event: sigma(ln d_L) = {float(jnp.sqrt(inv.cov[-1, -1])):.4f}")
print(f"  (no prior; inversion error after Jacobi scaling {float(inv.rel_error):.1e})")
print("wrote", path)
