"""GWFAST 1.1.2's own 90% sky areas on the events of sky_events.py.

Run in GWFAST's own venv (make_venvs.sh):
  benchmarks/peers/.venvs/gwfast/bin/python benchmarks/peers/run_gwfast_sky.py [--res 1000]

The network, waveform and conventions are run_gwfast.py's (ET triangle + two CE, TaylorF2
to f_ISCO, f_min = 1 Hz, Earth rotation on). GWFAST's Fisher matrix has 11 parameters; the
two aligned spins, which jaxsiren's non-spinning TaylorF2 lacks, are fixed with GWFAST's
own fixParams before its CovMatr inverts the rest, and compute_localization_region gives
Omega_90 from the (theta, phi) block, as GWFAST users get it.
"""

import argparse
import json
import time

from run_gwfast import HERE, build, params

import numpy as np  # isort: skip
from gwfast import fisherTools  # isort: skip


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--res", type=int, default=1000)
    parser.add_argument("--events", type=int, default=None, help="only the first N (a quick check)")
    parser.add_argument("--batch", type=int, default=20, help="events per GWFAST call")
    args = parser.parse_args()
    spec = json.loads((HERE / "events_sky.json").read_text())
    p = {k: v[: args.events] for k, v in params(spec["events"]).items()}
    net = build(spec["network"], True)
    par = dict(net.signals[next(iter(net.signals))].wf_model.ParNums)
    n = len(p["Mc"])
    t0 = time.perf_counter()
    # Every batch is kept as it finishes (a later failure loses no GWFAST time), and a
    # rerun of the same events and res resumes after the last one kept.
    partial = HERE / f"results_sky_gwfast_res{args.res}.partial.json"
    kept = json.loads(partial.read_text()) if partial.exists() else {}
    same = kept.get("events") == spec["events"]["mc"][:n]
    area, inv_err = (kept["omega90_deg2"], kept["inversion_error"]) if same else ([], [])
    # Batches of events bound GWFAST's memory (all 200 at once were killed on a 24 GiB VM).
    for lo in range(len(area), n, args.batch):
        part = {k: v[lo : lo + args.batch] for k, v in p.items()}
        fim = np.asarray(net.FisherMatr(part, res=args.res))
        fixed, par_fixed = fisherTools.fixParams(fim, par, ["chi1z", "chi2z"])
        cov, err = fisherTools.CovMatr(fixed)
        region = fisherTools.compute_localization_region(cov, par_fixed, part["theta"], perc_level=90)
        # GWFAST returns long doubles: plain floats for JSON.
        area += [float(x) for x in np.atleast_1d(region)]
        inv_err += [float(x) for x in np.atleast_1d(err)]
        state = {"events": spec["events"]["mc"][:n], "omega90_deg2": area, "inversion_error": inv_err}
        partial.write_text(json.dumps(state))
        print(f"{lo + len(part['Mc'])}/{n} events, {time.perf_counter() - t0:.0f} s", flush=True)
    seconds = time.perf_counter() - t0
    out = {
        "code": "gwfast",
        "version": "1.1.2",
        "res": args.res,
        "omega90_deg2": area,
        "inversion_error": inv_err,
        "s_per_event_fisher": seconds / n,
    }
    if args.events is None:
        (HERE / f"results_sky_gwfast_res{args.res}.json").write_text(json.dumps(out))
    print(
        json.dumps({"median_omega90_deg2": float(np.median(area)), "s_per_event": out["s_per_event_fisher"]})
    )


if __name__ == "__main__":
    main()
