"""The gradient of a catalog's mean d_L error with respect to the GRB prior width sigma_v,
by jax.grad through the posterior (truncated-normal closed form) — how much a better
inclination measurement buys, per unit sigma_v, for the paper's configuration B.

Usage: python examples/04_grad_sigma_v.py [--small] [--out DIR]
"""

import argparse
import pathlib

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp
import numpy as np

import jaxsiren as js
from jaxsiren.study import config, pipeline, plotting

parser = argparse.ArgumentParser()
parser.add_argument("--small", action="store_true")
parser.add_argument("--out", default="jaxsiren-results")
args = parser.parse_args()

cat = pipeline.simulate(config.preset("B").replace(n_events=100 if args.small else 1000))
fim, dl, v = jnp.asarray(cat.fisher), jnp.asarray(cat.dl), jnp.asarray(cat.v)


def mean_error(sigma_v):
    return jnp.mean(js.distance_error(fim, dl, v, js.FaceOnPrior(sigma_v)).sigma / dl)


grid = jnp.geomspace(1e-3, 0.2, 12 if args.small else 40)
values = jax.vmap(mean_error)(grid)
grads = jax.vmap(jax.grad(mean_error))(grid)
for s, val, g in list(zip(grid, values, grads, strict=True))[:: max(1, len(grid) // 6)]:
    print(f"sigma_v = {float(s):.4f}: <sigma_dL/dL> = {float(val):.4f}, d/d sigma_v = {float(g):.3f}")

import matplotlib.pyplot as plt  # noqa: E402

fig, ax = plt.subplots(figsize=(5, 3.6))
ax.plot(grid, values, label=r"$\langle\sigma_{d_L}/d_L\rangle$")
ax2 = ax.twinx()
ax2.plot(grid, grads, "r--", label="jax.grad")
ax.set_xscale("log")
ax.set_xlabel(r"$\sigma_v$")
ax.set_ylabel(r"$\langle\sigma_{d_L}/d_L\rangle$")
ax2.set_ylabel(r"$\partial\langle\sigma/d_L\rangle/\partial\sigma_v$", color="r")
pathlib.Path(args.out).mkdir(parents=True, exist_ok=True)
files = plotting.save(fig, f"{args.out}/grad_sigma_v")
print("wrote", *files)
np.testing.assert_allclose(
    grads[0], (mean_error(grid[0] * 1.001) - mean_error(grid[0] * 0.999)) / (grid[0] * 0.002), rtol=1e-4
)
