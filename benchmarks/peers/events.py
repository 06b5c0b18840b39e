"""Draw the fixed event set the peer comparison runs on, and jaxsiren's results for it.

Writes, beside this script (git-ignored):
  events.json            the events in jaxsiren's convention and in the peers' (ra, dec,
                         iota, GMST, Gpc), plus the network (sites, angles, PSD files);
  results_jaxsiren.json  network SNR, the (d_L, v) Fisher block (Earth rotation on and
                         off) and seconds per event after compilation (SNR, (d_L, v)
                         Fisher, full 9x9 Fisher).

Usage (jaxsiren's own venv, from the repository root):
  python benchmarks/peers/events.py [--events 50] [--seed 7]
"""

import argparse
import json
import math
import sys
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)
import numpy as np

import jaxsiren as js
from jaxsiren.constants import SIDEREAL_DAY_S
from jaxsiren.gw.fisher import ALL_PARAMETERS

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from _events import bns_batch  # noqa: E402

HERE = Path(__file__).resolve().parent
PSD_DIR = Path(js.__file__).resolve().parent / "data" / "psd"


def best_of(fn, repeats=3):
    """Seconds of the fastest of `repeats` calls (after one call that compiles)."""
    jax.block_until_ready(fn())
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn())
        times.append(time.perf_counter() - t0)
    return min(times)


def network_description(net):
    """Sites and angles (degrees) of each interferometer, and its ASD file."""
    files = {"ET-D": "et_d_asd.txt", "CE2-40-CBO": "ce2_40km_cbo_asd.txt"}
    return [
        {
            "name": d.name,
            "latitude_deg": math.degrees(d.latitude),
            "longitude_deg": math.degrees(d.longitude),
            "gamma_deg": math.degrees(d.gamma),
            "zeta_deg": math.degrees(d.zeta),
            "asd_file": str(PSD_DIR / files[d.noise.name]),
        }
        for d in net.detectors
    ]


def event_spec(n: int, seed: int):
    """(events, ET+CE network, JSON spec for the peers) of `n` BNS events from `seed`."""
    ev = jax.tree.map(np.asarray, bns_batch(n, seed=seed))
    net = js.network("ET+CE")
    events = {k: getattr(ev, k).tolist() for k in js.SOURCE_FIELDS}
    # The peers' conventions: ra = phi and dec = pi/2 - theta (at t = 0 the Earth-fixed and
    # inertial axes coincide), iota = arccos v, d_L in Gpc (GWFAST), t_c as a fraction of a
    # sidereal day (GWFAST's "GMST"), so that the Earth has turned by the same angle at merger.
    events.update(
        ra=ev.phi.tolist(),
        dec=(np.pi / 2 - ev.theta).tolist(),
        iota=np.arccos(ev.v).tolist(),
        dl_gpc=(ev.dl / 1e3).tolist(),
        tc_sidereal_days=(ev.tc / SIDEREAL_DAY_S).tolist(),
    )
    return ev, net, {"n": n, "seed": seed, "events": events, "network": network_description(net)}


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--events", type=int, default=50)
    parser.add_argument("--seed", type=int, default=7)
    args = parser.parse_args()
    ev, net, spec = event_spec(args.events, args.seed)
    (HERE / "events.json").write_text(json.dumps(spec))

    n = args.events
    out = {"code": "jaxsiren", "version": js.__version__ if hasattr(js, "__version__") else "0.1.0"}
    for rot in (True, False):
        tag = "rot" if rot else "norot"
        out[f"snr_{tag}"] = np.asarray(js.snr(ev, net, earth_rotation=rot)).tolist()
        out[f"fisher_dl_v_{tag}"] = np.asarray(js.fisher_matrix(ev, net, earth_rotation=rot)).tolist()
    out["s_per_event"] = {
        "snr": best_of(lambda: js.snr(ev, net)) / n,
        "fisher_dl_v": best_of(lambda: js.fisher_matrix(ev, net)) / n,
        "fisher_full": best_of(lambda: js.fisher_matrix(ev, net, ALL_PARAMETERS)) / n,
    }
    out["full_parameters"] = list(ALL_PARAMETERS)
    (HERE / "results_jaxsiren.json").write_text(json.dumps(out))
    print(json.dumps(out["s_per_event"]))


if __name__ == "__main__":
    main()
