"""Draw the fixed event set the peer comparison runs on, and jaxsiren's results for it.

Writes, beside this script (git-ignored):
  events.json            the events in jaxsiren's convention and in the peers' (ra, dec,
                         iota, GMST, Gpc), plus the network (sites, angles, PSD files);
  results_jaxsiren.json  network SNR, the (d_L, v) Fisher block (Earth rotation on and
                         off) and seconds per event after compilation (SNR, (d_L, v)
                         Fisher, full 9x9 Fisher).

With ``--waveform`` other than TaylorF2 (ripple's IMRPhenomD, IMRPhenomD_NRTidalv2), the
events get aligned spins (and Lambda for NRTidalv2), ``--population bbh`` draws binary
black holes instead, and the files are events_{waveform}_{population}.json and
results_jaxsiren_{waveform}_{population}.json, with the full Fisher's marginalised
sigma(d_L)/d_L and sigma(v) too (invariant under the codes' different parametrisations
of the other parameters).

Usage (jaxsiren's own venv, from the repository root):
  python benchmarks/peers/events.py [--events 50] [--seed 7] [--waveform W] [--population bns|bbh]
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


def bbh_batch(n: int, seed: int) -> js.SourceParams:
    """`n` BBH for the comparison (our test set, not a population model): source-frame
    masses uniform in 10-50 Msun, z uniform in 0.1-3, aligned spins uniform in +-0.5, the
    angles as `bns_batch`'s."""
    rng = np.random.default_rng(seed + 1)
    base = jax.tree.map(np.asarray, bns_batch(n, seed=seed))
    z = rng.uniform(0.1, 3.0, n)
    m1, m2 = rng.uniform(10.0, 50.0, n), rng.uniform(10.0, 50.0, n)
    eta = m1 * m2 / (m1 + m2) ** 2
    cosmo = js.FlatLambdaCDM(H0=67.8, Om=0.308)
    fields = {k: getattr(base, k) for k in ("theta", "phi", "psi", "v", "tc", "phic")}
    return js.SourceParams(
        mc=(m1 + m2) * eta**0.6 * (1 + z), eta=eta, dl=np.asarray(js.luminosity_distance(cosmo, z)), **fields,
        chi1=rng.uniform(-0.5, 0.5, n), chi2=rng.uniform(-0.5, 0.5, n),
    )  # fmt: skip


def event_spec(n: int, seed: int, waveform: str = "TaylorF2", population: str = "bns"):
    """(events, ET+CE network, JSON spec for the peers) of `n` events from `seed`."""
    if population == "bbh":
        ev = bbh_batch(n, seed)
    else:
        ev = jax.tree.map(np.asarray, bns_batch(n, seed=seed))
        if waveform != "TaylorF2":  # small aligned spins (|chi| <= 0.05), Lambda = 400 each
            rng = np.random.default_rng(seed + 2)
            tides = (
                {"lambda1": np.full(n, 400.0), "lambda2": np.full(n, 400.0)} if "Tidal" in waveform else {}
            )
            fields = {k: getattr(ev, k) for k in js.SOURCE_FIELDS if getattr(ev, k) is not None}
            spins = {"chi1": rng.uniform(-0.05, 0.05, n), "chi2": rng.uniform(-0.05, 0.05, n)}
            ev = js.SourceParams(**fields, **spins, **tides)
    net = js.network("ET+CE", waveform=waveform)
    events = {k: np.asarray(getattr(ev, k)).tolist() for k in js.SOURCE_FIELDS if getattr(ev, k) is not None}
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
    spec = {"n": n, "seed": seed, "waveform": waveform, "population": population}
    return ev, net, {**spec, "events": events, "network": network_description(net)}


def marginal_errors(fim, dl):
    """sigma(d_L)/d_L and sigma(v) from full Fisher matrices over `wrt` (d_L and v rows)."""
    cov = np.linalg.inv(np.asarray(fim))
    return cov[:, -1, -1] ** 0.5 / dl, cov[:, -2, -2] ** 0.5


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--events", type=int, default=50)
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument("--waveform", default="TaylorF2")
    parser.add_argument("--population", choices=("bns", "bbh"), default="bns")
    args = parser.parse_args()
    ev, net, spec = event_spec(args.events, args.seed, args.waveform, args.population)
    suffix = "" if args.waveform == "TaylorF2" else f"_{args.waveform}_{args.population}"
    (HERE / f"events{suffix}.json").write_text(json.dumps(spec))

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
    if suffix:  # the waveform's full set; d_L and v last, for `marginal_errors`
        wrt = tuple(p for p in js.waveform_parameters(net) if p not in ("v", "dl")) + ("v", "dl")
        fim = js.fisher_matrix(ev, net, wrt)
        out["sigma_dl_over_dl"], out["sigma_v"] = (
            x.tolist() for x in marginal_errors(fim, np.asarray(ev.dl))
        )
        out["s_per_event"]["fisher_full"] = best_of(lambda: js.fisher_matrix(ev, net, wrt)) / n
        out["full_parameters"] = list(wrt)
    (HERE / f"results_jaxsiren{suffix}.json").write_text(json.dumps(out))
    print(json.dumps(out["s_per_event"]))


if __name__ == "__main__":
    main()
