"""gwbench 0.8.9 on the event set of events.py: network SNR, (d_L, v) Fisher block, timings.

Run in gwbench's own venv (make_venvs.sh):
  benchmarks/peers/.venvs/gwbench/bin/python benchmarks/peers/run_gwbench.py [--df 0.0625]

Same network as jaxsiren's "ET+CE": gwbench's built-in sites ET1, ET2, ET3 (one vertex,
arms rotated by 120 deg), C and S, which are the paper's Table 1 (physics_facts.md 5),
with jaxsiren's shipped ASD files as user PSDs; waveform 'tf2' (3.5PN TaylorF2, spins
zero), a uniform frequency grid from 1 Hz to f_ISCO = 1/(6^(3/2) pi M) with spacing df,
Earth rotation on (use_rot=1) or off. gwbench works one event at a time; derivatives by
numdifftools (central, order 2, step 1e-9) with the d_L derivative analytic, iota as
cos(iota) (conv_cos), i.e. exactly (d_L [Mpc], v). The full Fisher is over gwbench's
nine matching parameters: Mc eta DL tc phic iota ra dec psi.

Known convention difference (physics_facts.md 1.5): with Earth rotation, gwbench 0.8.9
dates each frequency by the 3.5PN t(f) of arXiv:0907.0700 Eq. 3.8b (jaxsiren and the
paper: the Newtonian t(f)).
"""

import argparse
import json
import logging
import time
from pathlib import Path

import numpy as np
from gwbench import Network
from gwbench.basic_relations import M_of_Mc_eta, f_isco_Msolar
from gwbench.utils import tc_offset as TC_OFFSET_S

HERE = Path(__file__).resolve().parent
SPEC = ["js-ETD_ET1", "js-ETD_ET2", "js-ETD_ET3", "js-CE_C", "js-CE_S"]
DL_V = "DL iota"
FULL = "Mc eta DL tc phic iota ra dec psi"


def user_psds(network):
    files = {d["name"][:2]: d["asd_file"] for d in network}
    return {
        "js-ETD": {"psd_file": files["ET"], "is_asd": True},
        "js-CE": {"psd_file": files["CE"], "is_asd": True},
    }


def event(e, i):
    """One event in gwbench's convention. gwbench turns the Earth to its orientation at
    tc + utils.tc_offset (25134.55 s; jaxsiren: at t_c), hence the shift of t_c."""
    p = {k: 0.0 for k in ("chi1x", "chi1y", "chi1z", "chi2x", "chi2y", "chi2z")}
    p.update(
        Mc=e["mc"][i], eta=e["eta"][i], DL=e["dl"][i], tc=e["tc"][i] - TC_OFFSET_S, phic=e["phic"][i],
        iota=e["iota"][i], ra=e["ra"][i], dec=e["dec"][i], psi=e["psi"][i], z=0.0,
    )  # fmt: skip
    return p


def analyse(params, psds, rotation, derivs, df):
    """(network SNR, Fisher over `derivs`) of one event."""
    f_hi = f_isco_Msolar(M_of_Mc_eta(params["Mc"], params["eta"]))
    f = np.arange(1.0, f_hi + df, df)
    net = Network(SPEC, logger_level="WARNING")
    net.set_net_vars(
        wf_model_name="tf2", f=f, inj_params=params, deriv_symbs_string=derivs,
        conv_cos=("iota",), conv_log=(), use_rot=int(rotation), user_psds=psds,
        ana_deriv_symbs_string="DL tc phic ra dec psi",
    )  # fmt: skip
    net.calc_snrs(only_net=1)
    net.calc_errors(only_net=1, derivs="num", step=1e-9, method="central", order=2)
    return float(net.snr), np.asarray(net.fisher), list(net.deriv_variables)


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--df", type=float, default=2.0**-4, help="frequency spacing [Hz] (gwbench's: 1/16)")
    parser.add_argument("--timing-events", type=int, default=10)
    args = parser.parse_args()
    logging.disable(logging.WARNING)
    spec = json.loads((HERE / "events.json").read_text())
    e, n = spec["events"], spec["n"]
    psds = user_psds(spec["network"])
    out = {"code": "gwbench", "version": "0.8.9", "df": args.df}
    for rot in (True, False):
        tag = "rot" if rot else "norot"
        snrs, blocks = [], []
        for i in range(n):
            snr, fim, names = analyse(event(e, i), psds, rot, DL_V, args.df)
            order = [names.index("DL"), names.index("cos_iota")]
            snrs.append(snr)
            blocks.append(fim[np.ix_(order, order)].tolist())
        out[f"snr_{tag}"], out[f"fisher_dl_v_{tag}"] = snrs, blocks
    m = args.timing_events
    seconds = {}
    for key, derivs in (("fisher_dl_v", DL_V), ("fisher_full", FULL)):
        analyse(event(e, 0), psds, True, derivs, args.df)  # warm caches
        t0 = time.perf_counter()
        for i in range(m):
            analyse(event(e, i), psds, True, derivs, args.df)
        seconds[key] = (time.perf_counter() - t0) / m
    # SNR alone: the detector responses and the inner product, no derivatives.
    t0 = time.perf_counter()
    for i in range(m):
        params = event(e, i)
        f = np.arange(1.0, f_isco_Msolar(M_of_Mc_eta(params["Mc"], params["eta"])) + args.df, args.df)
        net = Network(SPEC, logger_level="WARNING")
        net.set_net_vars(wf_model_name="tf2", f=f, inj_params=params, use_rot=1, user_psds=psds)
        net.calc_snrs(only_net=1)
    seconds["snr"] = (time.perf_counter() - t0) / m
    out["s_per_event"] = seconds
    out["full_parameters"] = FULL.split()
    (HERE / "results_gwbench.json").write_text(json.dumps(out))
    print(json.dumps(seconds))


if __name__ == "__main__":
    main()
