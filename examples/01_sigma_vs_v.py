"""The paper's Fig. "sigma vs v": d_L error against v = cos(iota) for one stationary ET-D
interferometer, GW170817-like masses at z = 0.5, 1, 2, 5, for sigma_v = 0.05 and 0.003.

Usage: python examples/01_sigma_vs_v.py [--small] [--out DIR]
"""

import argparse

import jax

jax.config.update("jax_enable_x64", True)

from jaxsiren.study import pipeline, plotting

parser = argparse.ArgumentParser()
parser.add_argument("--small", action="store_true", help="64 sky angles instead of 1024")
parser.add_argument("--out", default="jaxsiren-results")
args = parser.parse_args()

result = pipeline.sigma_vs_v_study(n_angles=64 if args.small else 1024)
files = plotting.save(plotting.plot_sigma_vs_v(result), f"{args.out}/sigma_vs_v")
for i, z in enumerate(result.z):
    print(
        f"z = {float(z):g}: sigma/dL at v = 0.75 and 1 ->",
        [f"{float(x):.4f}" for x in result.rel_error[i, :, [0, -1]].ravel()],
    )
print("wrote", *files)
