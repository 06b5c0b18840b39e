"""A catalog with your own counterpart prior: 1,000 ET+CE events whose GRBs measure v to
sigma_v = 0.01 (the measured-v prior of the paper's Sec. 5.1, any width), then the d_L
error in redshift bins beside 2 d_L/rho, written as CSV and a figure.

Usage: python examples/02_catalog_with_your_prior.py [--small] [--out DIR]
"""

import argparse

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np

from jaxsiren.sirens import catalog_io
from jaxsiren.study import config, pipeline, plotting

parser = argparse.ArgumentParser()
parser.add_argument("--small", action="store_true", help="100 events instead of 1,000")
parser.add_argument("--out", default="jaxsiren-results")
args = parser.parse_args()

cfg = config.Configuration(
    "my-prior",
    network="ET+CE",
    prior="measured_v",
    sigma_v=0.01,
    n_events=100 if args.small else 1000,
    seed=42,
)
cat = pipeline.simulate(cfg)
path = catalog_io.write_catalog(cat, f"{args.out}/my_prior_catalog.csv")
z = np.linspace(0.0, 5.0, 200)
fig = plotting.plot_error_z(
    {"ET+CE, measured v, sigma_v = 0.01": ({"mine": cat}, 5.0)}, (z, pipeline.lensing_curve(z))
)
files = plotting.save(fig, f"{args.out}/my_prior_error_z")
print(f"acceptance {cat.acceptance_rate:.3f}, SNR mean/std {cat.snr_stats()}")
inst, zero = np.mean(cat.sigma_inst / cat.dl), np.mean(cat.sigma_0 / cat.dl)
print(f"mean sigma_dL/dL = {inst:.4f}, mean 2/rho = {zero:.4f}")
print("wrote", path, *files)
