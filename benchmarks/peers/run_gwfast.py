"""GWFAST 1.1.2 on the event set of events.py: network SNR, (d_L, v) Fisher block, timings.

Run in GWFAST's own venv (make_venvs.sh):
  benchmarks/peers/.venvs/gwfast/bin/python benchmarks/peers/run_gwfast.py [--res 1000]
  ... run_gwfast.py --waveform IMRPhenomD --population bbh   (events.py with the same flags first)

With --waveform IMRPhenomD or IMRPhenomD_NRTidalv2: GWFAST's own implementations of those
(cut at Mf = 0.2, like ripple's), spins chi1z, chi2z and Lambda1, Lambda2 from the events,
and its full Fisher's marginalised sigma(d_L)/d_L and sigma(v) too (GWFAST's 11 or 13
parameters, tides as LambdaTilde and deltaLambda: reparametrisations of jaxsiren's).

Same network as jaxsiren's "ET+CE": the ET triangle ('T' at the ET1 site, arm bisector
gamma + 30 deg from East) and the two CE L's (bisector gamma + 45 deg), with jaxsiren's
shipped ASD files; TaylorF2_RestrictedPN (3.5PN phase, Newtonian amplitude, cut at
f_ISCO = 1/(6^(3/2) pi M), as the paper's 2 f_LSO), spins zero, f_min = 1 Hz, Earth
rotation on (useEarthMotion) or off. GWFAST has no separate (d_L, v) Fisher: its
FisherMatr computes all 11 TaylorF2 parameters (Mc, eta, dL, theta, phi, iota, psi,
tcoal, Phicoal, chi1z, chi2z), so the (d_L, v) timing is that call's; the block is
(dL [Gpc], iota) converted to (d_L [Mpc], v = cos iota).

Known convention differences: with Earth rotation, GWFAST dates each frequency by the 3.5PN
t(f) of arXiv:0907.0700 Eq. 3.8b (TaylorF2_RestrictedPN.tau_star; jaxsiren and the paper:
the Newtonian t(f)) and turns the Earth by 2 pi per 86400 s (jaxsiren: per sidereal day);
it interpolates S_n linearly in the table (jaxsiren: log-log).
"""

import argparse
import json
import os
import time
from pathlib import Path

os.environ.setdefault("JAX_PLATFORMS", "cpu")
import jax

jax.config.update("jax_enable_x64", True)
import numpy as np
from gwfast import waveforms
from gwfast.network import DetNet
from gwfast.signal import GWSignal

HERE = Path(__file__).resolve().parent


def build(detectors, rotation, waveform="TaylorF2"):
    """A GWFAST DetNet of jaxsiren's detectors (a triangle counted once)."""
    wf = waveforms.TaylorF2_RestrictedPN() if waveform == "TaylorF2" else getattr(waveforms, waveform)()
    signals, seen = {}, set()
    for d in detectors:
        site = (round(d["latitude_deg"], 9), round(d["longitude_deg"], 9))
        if d["zeta_deg"] < 89.0:  # ET: one 'T' for its three co-located V's
            if site in seen:
                continue
            seen.add(site)
            shape, bisector = "T", d["gamma_deg"] + 0.5 * d["zeta_deg"]
        else:
            shape, bisector = "L", d["gamma_deg"] + 45.0
        signals[d["name"]] = GWSignal(
            wf,
            psd_path=d["asd_file"],
            detector_shape=shape,
            det_lat=d["latitude_deg"],
            det_long=d["longitude_deg"],
            det_xax=bisector,
            is_ASD=True,
            useEarthMotion=rotation,
            fmin=1.0,
            verbose=False,
        )
    return DetNet(signals, verbose=False)


def params(e):
    n = len(e["mc"])
    return {
        "Mc": np.array(e["mc"]),
        "eta": np.array(e["eta"]),
        "dL": np.array(e["dl_gpc"]),
        "theta": np.array(e["theta"]),
        "phi": np.array(e["phi"]),
        "iota": np.array(e["iota"]),
        "psi": np.array(e["psi"]),
        "tcoal": np.array(e["tc_sidereal_days"]),
        "Phicoal": np.array(e["phic"]),
        "chi1z": np.array(e.get("chi1", np.zeros(n))),
        "chi2z": np.array(e.get("chi2", np.zeros(n))),
        **({"Lambda1": np.array(e["lambda1"]), "Lambda2": np.array(e["lambda2"])} if "lambda1" in e else {}),
    }


def dl_v_block(fim, iota):
    """(dL [Gpc], iota) rows of GWFAST's Fisher -> (d_L [Mpc], v = cos iota), (n, 2, 2)."""
    i_dl, i_iota = 2, 5
    sub = fim[[i_dl, i_iota]][:, [i_dl, i_iota]]  # (2, 2, n)
    jac = np.stack([np.full_like(iota, 1e-3), -1.0 / np.sin(iota)])  # d(dL_Gpc)/d(d_L), d(iota)/dv
    out = sub * jac[:, None, :] * jac[None, :, :]
    return np.moveaxis(out, -1, 0)


def timed(fn, repeats):
    fn()  # compile
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--res", type=int, default=1000, help="GWFAST frequency points (its default 1000)")
    parser.add_argument("--timing-events", type=int, default=10)
    parser.add_argument("--waveform", default="TaylorF2")
    parser.add_argument("--population", choices=("bns", "bbh"), default="bns")
    args = parser.parse_args()
    suffix = "" if args.waveform == "TaylorF2" else f"_{args.waveform}_{args.population}"
    spec = json.loads((HERE / f"events{suffix}.json").read_text())
    p = params(spec["events"])
    out = {"code": "gwfast", "version": "1.1.2", "res": args.res}
    for rot in (True, False):
        tag = "rot" if rot else "norot"
        net = build(spec["network"], rot, args.waveform)
        out[f"snr_{tag}"] = np.asarray(net.SNR(p, res=args.res)).tolist()
        fim = np.asarray(net.FisherMatr(p, res=args.res))
        out[f"fisher_dl_v_{tag}"] = dl_v_block(fim, p["iota"]).tolist()
        if suffix and rot:
            cov = np.linalg.inv(np.moveaxis(fim, -1, 0))
            i_dl, i_iota = 2, 5  # dL [Gpc] and iota; sigma(v) = sin(iota) sigma(iota)
            out["sigma_dl_over_dl"] = (cov[:, i_dl, i_dl] ** 0.5 / p["dL"]).tolist()
            out["sigma_v"] = (cov[:, i_iota, i_iota] ** 0.5 * np.sin(p["iota"])).tolist()
    net = build(spec["network"], True, args.waveform)
    m = args.timing_events
    sub = {k: v[:m] for k, v in p.items()}
    out["s_per_event"] = {
        "snr": timed(lambda: np.asarray(net.SNR(p, res=args.res)), 3) / len(p["Mc"]),
        "fisher_full": timed(lambda: np.asarray(net.FisherMatr(sub, res=args.res)), 1) / m,
    }
    out["s_per_event"]["fisher_dl_v"] = out["s_per_event"]["fisher_full"]
    out["full_parameters"] = "Mc eta dL theta phi iota psi tcoal Phicoal chi1z chi2z".split()
    if "Tidal" in args.waveform:
        out["full_parameters"] += ["LambdaTilde", "deltaLambda"]
    (HERE / f"results_gwfast_res{args.res}{suffix}.json").write_text(json.dumps(out))
    print(json.dumps(out["s_per_event"]))


if __name__ == "__main__":
    main()
