"""sigma(H0)/H0 as a differentiable function of the design: its gradient with respect to
every knob of configuration B, then which detector's noise matters most
(d sigma(H0)/d ln a_k for each detector's noise amplitude a_k). Adapt the first lines to
your own configuration (a preset or `js.load_configuration("mine.toml")`).

Usage: python examples/05_design_gradient.py [--small] [--out DIR]
"""

import argparse
import json
import pathlib

import jax

jax.config.update("jax_enable_x64", True)

import jaxsiren as js

parser = argparse.ArgumentParser()
parser.add_argument("--small", action="store_true")
parser.add_argument("--out", default="jaxsiren-results")
args = parser.parse_args()

cfg = js.preset("B")  # or js.load_configuration("mine.toml")
grid = {"n_freq": 41} if args.small else {}
design = js.Design.from_config(cfg, **grid)
sample = js.population_sample(cfg, jax.random.key(0), 128 if args.small else 8192)

# The forecast and d sigma(H0)/H0 / d(every knob) in one compiled program; the same
# numbers as jax.value_and_grad(lambda d: js.forecast(d, sample).sigma_H0_over_H0)(design).
fc, grad = js.forecast_gradient(design, sample)
value = fc.sigma_H0_over_H0
print(f"{cfg.name}: sigma(H0)/H0 = {float(value):.4%}")
print(f"  d/d sigma_v = {float(grad.sigma_v):.4g}, d/d rho_th = {float(grad.snr_threshold):.3g}")
table = {}
for det, g in zip(design.network.detectors, grad.network.detectors, strict=True):
    # a d sigma/d a = d sigma/d ln a: the change for a 1% change of the noise amplitude x 100.
    table[det.name] = {
        "dsigma_dln_noise": float(g.noise_scale) * float(det.noise_scale),
        "dsigma_dgamma_per_rad": float(g.gamma),
        "dsigma_dlatitude_per_rad": float(g.latitude),
    }
    print(f"  {det.name:>8}: d sigma/d ln a = {table[det.name]['dsigma_dln_noise']:+.3e}")
out = pathlib.Path(args.out)
out.mkdir(parents=True, exist_ok=True)
(out / "design_gradient.json").write_text(json.dumps({"sigma_H0_over_H0": float(value), "detectors": table}))
print("wrote", out / "design_gradient.json")
