"""jaxsiren's 90% sky areas on a fixed event set, for the comparison with GWFAST's own.

Writes, beside this script (git-ignored):
  events_sky.json          the events (as events.py writes them) and the network;
  results_sky_jaxsiren.json  Omega_90 [deg^2] from the full 9x9 Fisher matrix, every other
                           parameter free (GWFAST's compute_localization_region convention),
                           Earth rotation on.

Usage (jaxsiren's own venv, from the repository root):
  python benchmarks/peers/sky_events.py [--events 200] [--seed 11]
then  benchmarks/peers/.venvs/gwfast/bin/python benchmarks/peers/run_gwfast_sky.py
and   python benchmarks/peers/compare_sky.py
"""

import argparse
import json
import sys
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)
import numpy as np

import jaxsiren as js
from jaxsiren.gw.fisher import ALL_PARAMETERS

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))
from events import event_spec  # noqa: E402


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--events", type=int, default=200)
    parser.add_argument("--seed", type=int, default=11)
    args = parser.parse_args()
    ev, net, spec = event_spec(args.events, args.seed)
    (HERE / "events_sky.json").write_text(json.dumps(spec))
    fim = js.fisher_matrix(ev, net, ALL_PARAMETERS)
    area = np.asarray(js.sky_area(fim, ev, ALL_PARAMETERS, cl=0.9))
    out = {"omega90_deg2": area.tolist(), "snr": np.asarray(js.snr(ev, net)).tolist()}
    (HERE / "results_sky_jaxsiren.json").write_text(json.dumps(out))
    print(f"median Omega_90 {np.median(area):.3g} deg^2 over {args.events} events")


if __name__ == "__main__":
    main()
