"""Figures of the paper from computed results (matplotlib). Nothing here recomputes physics.

Each ``plot_*`` function takes a result object and returns a matplotlib Figure; `save`
writes it as PNG and PDF atomically (a temporary file renamed into place).
"""

import os
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only; no display needed

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

_COLORS = ("tab:blue", "tab:red", "tab:green", "tab:purple", "tab:orange", "black")


def save(fig, stem: str | Path, formats=("png", "pdf"), dpi: int = 150) -> list[Path]:
    """Write `fig` to stem.png and stem.pdf; each file appears complete or not at all."""
    stem = Path(stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    written = []
    for fmt in formats:
        target = stem.with_suffix(f".{fmt}")
        fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=f".{fmt}")
        os.close(fd)
        try:
            fig.savefig(tmp, format=fmt, dpi=dpi, bbox_inches="tight")
            os.replace(tmp, target)
        finally:
            if os.path.exists(tmp):
                os.unlink(tmp)
        written.append(target)
    plt.close(fig)
    return written


def plot_sigma_vs_v(result) -> plt.Figure:
    """Paper Fig. sigma_vs_v: mean sigma_dL/d_L against v, solid/dashed for the two sigma_v.

    `result` has arrays ``v`` (n_v,), ``z`` (n_z,), ``sigma_v`` (n_s,) and ``rel_error``
    (n_z, n_s, n_v), as returned by `jaxsiren.pipeline.sigma_vs_v_study`.
    """
    fig, ax = plt.subplots(figsize=(5.2, 4.0))
    styles = ("-", "--", ":", "-.")
    for i, z in enumerate(np.asarray(result.z)):
        for j in range(len(result.sigma_v)):
            ax.plot(
                result.v,
                result.rel_error[i, j],
                ls=styles[j % len(styles)],
                color=_COLORS[i % len(_COLORS)],
                label=f"z = {z:g}" if j == 0 else None,
            )
    handles, labels = ax.get_legend_handles_labels()
    for j, s in enumerate(np.asarray(result.sigma_v)):
        handles.append(plt.Line2D([], [], color="gray", ls=styles[j % len(styles)]))
        labels.append(rf"$\sigma_v = {s:g}$")
    ax.legend(handles, labels, fontsize=8, ncol=2)
    ax.set_yscale("log")
    ax.set_xlabel(r"$v = \cos\iota$")
    ax.set_ylabel(r"$\langle\sigma_{\Delta d_L}/d_L\rangle_{\theta,\phi,\psi}$")
    ax.set_title(f"one stationary {result.detector} interferometer, GW170817-like masses", fontsize=9)
    ax.grid(alpha=0.3, which="both")
    return fig
