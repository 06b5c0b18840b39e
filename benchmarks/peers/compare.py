"""Agreement and speed tables of jaxsiren against GWFAST and gwbench, into benchmarks/README.md.

Reads results_jaxsiren.json, results_gwfast_res*.json and results_gwbench.json (written by
events.py, run_gwfast.py and run_gwbench.py) and replaces the text between the markers
<!-- peers:begin --> and <!-- peers:end --> of benchmarks/README.md. Plain Python (no
jaxsiren import), so any of the three venvs can run it.
"""

import json
import platform
import sys
from datetime import date
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
README = HERE.parent / "README.md"
BEGIN, END = "<!-- peers:begin -->", "<!-- peers:end -->"


def load(name):
    path = HERE / name
    return json.loads(path.read_text()) if path.exists() else None


def rel(peer, ours):
    return np.abs(np.asarray(peer) / np.asarray(ours) - 1.0)


def agreement_rows(ours, peer, label):
    rows = []
    for tag, rotation in (("rot", "on"), ("norot", "off")):
        snr = rel(peer[f"snr_{tag}"], ours[f"snr_{tag}"])
        a, b = np.asarray(ours[f"fisher_dl_v_{tag}"]), np.asarray(peer[f"fisher_dl_v_{tag}"])
        cells = [snr] + [rel(b[:, i, j], a[:, i, j]) for i, j in ((0, 0), (0, 1), (1, 1))]
        text = " | ".join(f"{np.median(c):.1e} / {np.max(c):.1e}" for c in cells)
        rows.append(f"| {label} | {rotation} | {text} |")
    return rows


def main():
    ours = load("results_jaxsiren.json")
    gwf = load("results_gwfast_res1000.json")
    peers = [(f"GWFAST {gwf['version']} (res {gwf['res']})", gwf)] if gwf else []
    gwb = load("results_gwbench.json")
    if gwb:
        peers.append((f"gwbench {gwb['version']} (df {gwb['df']:g} Hz)", gwb))
    if ours is None or not peers:
        sys.exit("run events.py and at least one peer script first")
    n = len(ours["snr_rot"])
    lines = [
        BEGIN,
        f"Written by `benchmarks/peers/compare.py` on {date.today().isoformat()} ({platform.machine()}, "
        f"{n} BNS of `benchmarks/_events.py`, seed of `events.py`, ET+CE, f_min = 1 Hz, spins zero).",
        "",
        "Agreement: |peer/jaxsiren - 1|, median / max over the events, for the network SNR and",
        "the (d_L [Mpc], v) Fisher block.",
        "",
        "| code | Earth rotation | SNR | F_dd | F_dv | F_vv |",
        "|---|---|---|---|---|---|",
    ]
    for label, peer in peers:
        lines += agreement_rows(ours, peer, label)
    if len(peers) == 2:  # the peers against each other: what two independent codes differ by
        lines += agreement_rows(peers[1][1], peers[0][1], "GWFAST against gwbench")
    lines += [
        "",
        "Speed: seconds per event after compilation, Earth rotation on, same machine, one run",
        "after another. jaxsiren on the same events in one batch; GWFAST vectorises over its",
        "events too; gwbench runs one event at a time. GWFAST has no (d_L, v)-only Fisher: its",
        "column is its full Fisher call (11 parameters). Full Fisher: jaxsiren 9, gwbench 9",
        "(Mc eta DL tc phic iota ra dec psi), GWFAST 11 (+ chi1z, chi2z).",
        "",
        "| code | SNR s/event | (d_L, v) Fisher s/event | full Fisher s/event |",
        "|---|---|---|---|",
    ]
    s = ours["s_per_event"]
    lines.append(f"| jaxsiren | {s['snr']:.2e} | {s['fisher_dl_v']:.2e} | {s['fisher_full']:.2e} |")
    for label, peer in peers:
        p = peer["s_per_event"]
        ratio = {k: p[k] / s[k] for k in ("snr", "fisher_dl_v", "fisher_full")}
        lines.append(
            f"| {label} | {p['snr']:.2e} ({ratio['snr']:.0f}x) | {p['fisher_dl_v']:.2e} "
            f"({ratio['fisher_dl_v']:.0f}x) | {p['fisher_full']:.2e} ({ratio['fisher_full']:.0f}x) |"
        )
    lines += [
        "",
        "(In brackets: the peer's time over jaxsiren's.)",
        "",
        "With Earth rotation, both peers date each frequency by the 3.5PN t(f) of",
        "arXiv:0907.0700 Eq. 3.8b; jaxsiren uses the paper's Newtonian t(f) (Sec. 2.1). That is",
        "the whole of the larger rotation-on differences: with the 3.5PN t(f) substituted into",
        "jaxsiren (a one-off check, 2026-12-16), the SNRs agree to 1.5e-5 (gwbench) and 4.7e-5",
        "(GWFAST, which also turns the Earth once per 86400 s) at most.",
        END,
    ]
    write_section(lines, BEGIN, END, "## Side by side with GWFAST and gwbench (`benchmarks/peers/`)")


def write_section(lines, begin, end, heading):
    """Put `lines` (from `begin` to `end`) into benchmarks/README.md, replacing the text
    between the markers, or under `heading` at the end the first time; and print them."""
    text = README.read_text()
    if begin in text:
        head, rest = text.split(begin, 1)
        text = head + "\n".join(lines) + rest.split(end, 1)[1]
    else:
        text = text.rstrip("\n") + f"\n\n{heading}\n\n" + "\n".join(lines) + "\n"
    README.write_text(text)
    print("\n".join(lines))


if __name__ == "__main__":
    main()
