"""Agreement and speed of jaxsiren's ripple IMR waveforms against GWFAST's own, into
benchmarks/README.md between <!-- peers-imr:begin --> and <!-- peers-imr:end -->.

Reads results_jaxsiren_{W}_{P}.json and results_gwfast_res1000_{W}_{P}.json (events.py and
run_gwfast.py with --waveform W --population P) for every pair present. Beside the SNR and
the (d_L, v) block: the full Fisher's marginalised sigma(d_L)/d_L and sigma(v), which do
not depend on how each code parametrises the other parameters (GWFAST: t_c in days, d_L in
Gpc, LambdaTilde and deltaLambda; jaxsiren: seconds, Mpc, Lambda1 and Lambda2).
Plain Python, as compare.py.
"""

import platform
import sys
from datetime import date
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from compare import agreement_rows, load, rel, write_section  # noqa: E402

BEGIN, END = "<!-- peers-imr:begin -->", "<!-- peers-imr:end -->"
CASES = [(w, p) for w in ("IMRPhenomD", "IMRPhenomD_NRTidalv2") for p in ("bns", "bbh")]


def main():
    found = []
    for waveform, population in CASES:
        suffix = f"_{waveform}_{population}"
        ours, peer = load(f"results_jaxsiren{suffix}.json"), load(f"results_gwfast_res1000{suffix}.json")
        if ours and peer:
            found.append((waveform, population, ours, peer))
    if not found:
        sys.exit("run events.py and run_gwfast.py with --waveform and --population first")
    lines = [
        BEGIN,
        f"Written by `benchmarks/peers/compare_imr.py` on {date.today().isoformat()} ({platform.machine()}, "
        "ET+CE, f_min = 1 Hz; jaxsiren's ripple 0.4.1 waveforms against GWFAST 1.1.2's own).",
        "",
        "| waveform | events | Earth rotation | SNR | F_dd | F_dv | F_vv |",
        "|---|---|---|---|---|---|---|",
    ]
    for waveform, population, ours, peer in found:
        n = len(ours["snr_rot"])
        for row in agreement_rows(ours, peer, waveform):
            lines.append(row.replace(f"| {waveform} |", f"| {waveform} | {n} {population.upper()} |", 1))
    lines += [
        "",
        "Marginalised errors from each code's full Fisher matrix, Earth rotation on:",
        "|GWFAST/jaxsiren - 1|, median / max.",
        "",
        "| waveform | events | parameters (jaxsiren / GWFAST) | sigma(d_L)/d_L | sigma(v) |",
        "|---|---|---|---|---|",
    ]
    for waveform, population, ours, peer in found:
        cells = [rel(peer[k], ours[k]) for k in ("sigma_dl_over_dl", "sigma_v")]
        text = " | ".join(f"{np.median(c):.1e} / {np.max(c):.1e}" for c in cells)
        counts = f"{len(ours['full_parameters'])} / {len(peer['full_parameters'])}"
        lines.append(f"| {waveform} | {len(ours['snr_rot'])} {population.upper()} | {counts} | {text} |")
    lines += [
        "",
        "Speed: seconds per event after compilation, Earth rotation on (in brackets: GWFAST's over",
        "jaxsiren's).",
        "",
        "| waveform | events | jaxsiren SNR | GWFAST SNR | jaxsiren full Fisher | GWFAST full Fisher |",
        "|---|---|---|---|---|---|",
    ]
    for waveform, population, ours, peer in found:
        s, p = ours["s_per_event"], peer["s_per_event"]
        cells = [f"{s[k]:.2e} | {p[k]:.2e} ({p[k] / s[k]:.0f}x)" for k in ("snr", "fisher_full")]
        lines.append(f"| {waveform} | {population.upper()} | " + " | ".join(cells) + " |")
    lines.append(END)
    write_section(
        lines, BEGIN, END, "## IMR waveforms side by side with GWFAST (`benchmarks/peers/compare_imr.py`)"
    )


if __name__ == "__main__":
    main()
