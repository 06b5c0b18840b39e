"""jaxsiren's 90% sky areas against GWFAST's own, event by event, into benchmarks/README.md.

Reads results_sky_jaxsiren.json and results_sky_gwfast_res1000.json (sky_events.py and
run_gwfast_sky.py) and replaces the text between <!-- sky:begin --> and <!-- sky:end -->
of benchmarks/README.md: the median and largest |GWFAST/jaxsiren - 1| of Omega_90, and
each event beyond 5% with its SNR and area, for the reader to judge. Plain Python (no
jaxsiren import). Exits with status 1 if the median exceeds 1% (the issue's bound).
"""

import json
import platform
import sys
from datetime import date
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from compare import write_section  # noqa: E402

BEGIN, END = "<!-- sky:begin -->", "<!-- sky:end -->"
MEDIAN_BOUND, EVENT_BOUND = 0.01, 0.05


def main():
    ours = json.loads((HERE / "results_sky_jaxsiren.json").read_text())
    gwf = json.loads((HERE / "results_sky_gwfast_res1000.json").read_text())
    spec = json.loads((HERE / "events_sky.json").read_text())
    a, b = np.asarray(ours["omega90_deg2"]), np.asarray(gwf["omega90_deg2"])
    snr = np.asarray(ours["snr"])
    rel = np.abs(b / a - 1.0)
    far = np.nonzero(rel > EVENT_BOUND)[0]
    lines = [
        BEGIN,
        f"Written by `benchmarks/peers/compare_sky.py` on {date.today().isoformat()} ({platform.machine()}, "
        f"{len(a)} BNS of `benchmarks/_events.py`, seed {spec['seed']}, ET+CE, f_min = 1 Hz, "
        "Earth rotation on; "
        f"GWFAST {gwf['version']} res {gwf['res']}, its 11x11 Fisher with the two spins fixed, "
        "every other parameter free).",
        "",
        "| Omega_90 [deg^2] | jaxsiren | GWFAST |",
        "|---|---|---|",
        *(
            f"| {q} quantile | {np.quantile(a, float(q)):.4g} | {np.quantile(b, float(q)):.4g} |"
            for q in ("0.1", "0.5", "0.9")
        ),  # fmt: skip
        "",
        f"|GWFAST/jaxsiren - 1|: median {np.median(rel):.2e}, 90th percentile {np.quantile(rel, 0.9):.2e}, "
        f"max {rel.max():.2e}; {far.size} of {len(a)} events beyond {EVENT_BOUND:.0%}.",
    ]
    if far.size:
        lines += ["", "| event | SNR | jaxsiren | GWFAST | GWFAST inversion error |", "|---|---|---|---|---|"]
        err = np.asarray(gwf["inversion_error"])
        lines += [f"| {i} | {snr[i]:.1f} | {a[i]:.4g} | {b[i]:.4g} | {err[i]:.1e} |" for i in far]
    lines.append(END)
    write_section(
        lines, BEGIN, END, "## Sky areas side by side with GWFAST (`benchmarks/peers/compare_sky.py`)"
    )
    if np.median(rel) > MEDIAN_BOUND:
        sys.exit(f"median |GWFAST/jaxsiren - 1| = {np.median(rel):.2e} exceeds {MEDIAN_BOUND}")


if __name__ == "__main__":
    main()
