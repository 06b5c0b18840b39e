"""Figures of the paper from computed results (matplotlib). Nothing here recomputes physics.

Each ``plot_*`` function takes a result object and returns a matplotlib Figure; `save`
writes it as PNG and PDF atomically (a temporary file renamed into place).
"""

from pathlib import Path

# No matplotlib.use(): choosing the backend is the user's (a notebook keeps its own); on a
# machine without a display matplotlib falls back to Agg by itself.
import jax
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np

from jaxsiren._compile import jit
from jaxsiren._io import atomic_write

_COLORS = ("tab:blue", "tab:red", "tab:green", "tab:purple", "tab:orange", "black")


def save(fig, stem: str | Path, formats=("png", "pdf"), dpi: int = 150) -> list[Path]:
    """Write `fig` to stem.png and stem.pdf; each file appears complete or not at all.

    Every figure here is laid out by `tight_layout`, so the page is the figure (no
    ``bbox_inches="tight"``, which draws each figure twice: 40% of the saving time)."""
    stem = Path(stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    written = []
    for fmt in formats:
        target = stem.with_suffix(f".{fmt}")
        written.append(atomic_write(target, lambda f, fmt=fmt: fig.savefig(f, format=fmt, dpi=dpi)))
    plt.close(fig)
    return written


def plot_sigma_vs_v(result) -> plt.Figure:
    """Paper Fig. sigma_vs_v: mean sigma_dL/d_L against v, solid/dashed for the two sigma_v.

    `result` has arrays ``v`` (n_v,), ``z`` (n_z,), ``sigma_v`` (n_s,) and ``rel_error``
    (n_z, n_s, n_v), as returned by `jaxsiren.study.pipeline.sigma_vs_v_study`.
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
    fig.tight_layout()
    return fig


def binned_mean(x, y, edges):
    """Mean of y in bins of x (NaN where a bin is empty); bin centres."""
    x, y = np.asarray(x), np.asarray(y)
    idx = np.digitize(x, edges) - 1
    means = np.array([np.mean(y[idx == k]) if np.any(idx == k) else np.nan for k in range(len(edges) - 1)])
    return 0.5 * (edges[1:] + edges[:-1]), means


def plot_redshift_distributions(panels: dict, theory: tuple, z_max: float = 10.0) -> plt.Figure:
    """Paper Fig. z_distribution: histograms of detected z with the theory P(z).

    `panels` maps a panel title to {label: catalog}; `theory` is (z, P(z)).
    """
    fig, axes = plt.subplots(1, len(panels), figsize=(5.0 * len(panels), 3.8), squeeze=False)
    bins = np.linspace(0.0, z_max, 41)
    for ax, (title, cats) in zip(axes[0], panels.items(), strict=True):
        for k, (label, cat) in enumerate(cats.items()):
            # Normalised as P(z) on (0, z_max) over all *drawn* sources: the detected
            # fraction shows as the histogram falling below the theory curve.
            w = np.full(len(cat), 1.0 / (cat.n_drawn * np.diff(bins)[0]))
            ax.hist(cat.z, bins=bins, weights=w, histtype="step", lw=1.5, color=_COLORS[k], label=label)
        ax.plot(*theory, color="tab:red", lw=1.2, ls="--", label="theory")
        ax.set_xlabel("z")
        ax.set_ylabel("P(z)")
        ax.set_title(title, fontsize=10)
        ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def plot_error_z(panels: dict, lensing: tuple) -> plt.Figure:
    """Paper Fig. error_z: mean fractional d_L error in 10 z bins, with 2 d_L/rho and lensing.

    `panels` maps a title to ({label: catalog}, z_max of the bins); `lensing` is (z, sigma/d_L).
    """
    fig, axes = plt.subplots(1, len(panels), figsize=(5.0 * len(panels), 3.8), squeeze=False)
    for ax, (title, (cats, z_hi)) in zip(axes[0], panels.items(), strict=True):
        edges = np.linspace(0.0, z_hi, 11)
        for k, (label, cat) in enumerate(cats.items()):
            zc, inst = binned_mean(cat.z, cat.sigma_inst / cat.dl, edges)
            _, s0 = binned_mean(cat.z, cat.sigma_0 / cat.dl, edges)
            ax.plot(zc, inst, "o-", color=_COLORS[k], label=rf"{label}: $\sigma_{{\Delta d_L}}$")
            ax.plot(zc, s0, "s--", color=_COLORS[k], ms=3, label=rf"{label}: $2 d_L/\rho$")
        zl, sl = lensing
        keep = zl <= z_hi
        ax.plot(zl[keep], sl[keep], "k-.", label="lensing")
        ax.set_xlabel("z")
        ax.set_ylabel(r"$\sigma/d_L$")
        ax.set_title(title, fontsize=10)
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def plot_mock_data(panels: dict, fiducial: dict) -> plt.Figure:
    """Paper Fig. mock data: d_obs with 1-sigma errors and the binned mean 1-sigma band.

    `panels` maps a title to (catalog, z_max shown); `fiducial` maps the same title to
    (z, d_L(z)) of the fiducial cosmology.
    """
    n = len(panels)
    cols = 2 if n > 1 else 1
    rows = (n + 1) // 2
    fig, axes = plt.subplots(rows, cols, figsize=(5.0 * cols, 3.6 * rows), squeeze=False)
    for ax, (title, (cat, z_hi)) in zip(axes.ravel(), panels.items(), strict=False):
        keep = cat.z <= z_hi
        gpc = 1e-3
        ax.errorbar(
            cat.z[keep], cat.d_obs[keep] * gpc, yerr=cat.sigma_tot[keep] * gpc,
            fmt=".", ms=2, lw=0.4, color="tab:blue", alpha=0.6, label="mock data",
        )  # fmt: skip
        zf, dlf = fiducial[title]
        edges = np.linspace(0.0, z_hi, 21)
        zc, rel = binned_mean(cat.z, cat.sigma_tot / cat.dl, edges)
        dl_c = np.interp(zc, zf, dlf)
        ok = np.isfinite(rel)
        lo, hi = (dl_c * (1 - rel))[ok] * gpc, (dl_c * (1 + rel))[ok] * gpc
        ax.fill_between(zc[ok], lo, hi, color="tab:orange", alpha=0.35, label=r"mean $1\sigma$")
        sel = zf <= z_hi
        ax.plot(zf[sel], dlf[sel] * gpc, "k-", lw=1, label=r"fiducial $\Lambda$CDM")
        ax.set_xlabel("z")
        ax.set_ylabel(r"$d_L$ [Gpc]")
        ax.set_title(title, fontsize=10)
        ax.legend(fontsize=7)
    for ax in axes.ravel()[n:]:
        ax.set_visible(False)
    fig.tight_layout()
    return fig


def plot_sfr_comparison(cats: dict, theories: dict, z_max: float = 10.0) -> plt.Figure:
    """Paper Fig. SFR_comparison: detected z of one configuration under several SFRs.

    `cats` maps an SFR label to a catalog, `theories` the same label to (z, P(z)).
    """
    fig, ax = plt.subplots(figsize=(5.2, 3.8))
    bins = np.linspace(0.0, z_max, 41)
    colors = {"hopkins": "tab:red", "kistler": "tab:blue", "fiducial": "black"}
    for k, (label, cat) in enumerate(cats.items()):
        c = colors.get(label.lower().split()[0], _COLORS[k])
        w = np.full(len(cat), 1.0 / (cat.n_drawn * np.diff(bins)[0]))
        ax.hist(cat.z, bins=bins, weights=w, histtype="step", color=c, lw=1.4, label=label)
        ax.plot(*theories[label], color=c, lw=1.0, ls="--")
    ax.set_xlabel("z")
    ax.set_ylabel("P(z)")
    ax.legend(fontsize=8)
    ax.set_title("detected events (histograms) and theory P(z) (dashed)", fontsize=9)
    fig.tight_layout()
    return fig


def plot_lcdm_errors(subsets: dict, h0: float, target: float = 0.01) -> plt.Figure:
    """Paper Fig. lcdm error: sigma(H0)/H0 and sigma(Om) against the number of events.

    `subsets` maps a label to a `jaxsiren.analysis.inference.SubsetErrors`; the line is the median
    over random subsets, the band their 16-84% range, dotted the N^(-1/2) law of the first.
    """
    fig, axes = plt.subplots(1, 2, figsize=(10.0, 3.8))
    for k, (label, sub) in enumerate(subsets.items()):
        for i, ax in enumerate(axes):
            vals = sub.sigmas[..., i] / (h0 if i == 0 else 1.0)
            med = np.median(vals, axis=0)
            lo, hi = np.percentile(vals, [16, 84], axis=0)
            ax.plot(sub.sizes, med, "o-", color=_COLORS[k], ms=3, label=label)
            ax.fill_between(sub.sizes, lo, hi, color=_COLORS[k], alpha=0.15)
            if k == 0:
                a = np.exp(np.mean(np.log(med) + 0.5 * np.log(sub.sizes)))
                n = np.linspace(sub.sizes[0], sub.sizes[-1], 100)
                ax.plot(n, a / np.sqrt(n), ":", color=_COLORS[k], label=rf"{label}: $\propto N^{{-1/2}}$")
    axes[0].axhline(target, color="gray", lw=1.0)
    axes[0].set_ylabel(r"$\sigma(H_0)/H_0$")
    axes[1].set_ylabel(r"$\sigma(\Omega_m)$")
    for ax in axes:
        ax.set_xlabel("number of events")
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def kde_2d(samples, n_grid: int = 80, pad: float = 0.15):
    """Gaussian kernel density of 2-D samples on a grid: (x, y, density (n_grid, n_grid)).

    Kernel: the samples' covariance times Scott's factor n^(-1/3) (2-D), evaluated exactly
    (no binning); the grid spans the samples' range padded by `pad` of it. Points and
    samples are whitened by the kernel's Cholesky factor about the samples' mean, so each
    quadratic form is |a - b|^2 of O(10) numbers (float64 when JAX's x64 is on; a
    figure's ~1e-7 relative under float32).
    """
    s = np.asarray(samples, dtype=float)
    n = s.shape[0]
    cov = np.cov(s.T) * n ** (-1.0 / 3.0)
    lo, hi = s.min(0), s.max(0)
    span = hi - lo
    x = np.linspace(lo[0] - pad * span[0], hi[0] + pad * span[0], n_grid)
    y = np.linspace(lo[1] - pad * span[1], hi[1] + pad * span[1], n_grid)
    pts = np.stack(np.meshgrid(x, y, indexing="ij"), -1).reshape(-1, 2)
    # cov = L L^T, so d^T cov^-1 d = |L^-1 d|^2.
    white = np.linalg.inv(np.linalg.cholesky(cov)).T
    mean = s.mean(0)
    a, b = (pts - mean) @ white, (s - mean) @ white
    n_pad = -n % _KDE_BLOCK  # padded samples weigh nothing
    b = np.concatenate([b, np.zeros((n_pad, 2))])
    weight = np.concatenate([np.ones(n), np.zeros(n_pad)])
    sums = np.asarray(_kernel_sums(a, b.reshape(-1, _KDE_BLOCK, 2), weight.reshape(-1, _KDE_BLOCK)))
    dens = sums / (n * 2 * np.pi * np.sqrt(np.linalg.det(cov)))
    return x, y, dens.reshape(n_grid, n_grid)


_KDE_BLOCK = 512


@jit
def _kernel_sums(a, b, weight):
    """Sum over the samples b (blocks of `_KDE_BLOCK`) of w exp(-|a - b|^2 / 2), per point a.

    Compiled, one fused loop per block: 50 ms for 8,000 samples on 6,400 points, where
    numpy took 1.1 s (a full run's 8 posteriors: 9 s of its figures)."""

    def block(total, blk):
        bb, w = blk
        q = (a[:, None, 0] - bb[None, :, 0]) ** 2 + (a[:, None, 1] - bb[None, :, 1]) ** 2
        return total + jnp.sum(jnp.exp(-0.5 * q) * w, axis=-1), None

    return jax.lax.scan(block, jnp.zeros(a.shape[0], dtype=a.dtype), (b, weight))[0]


def credible_levels(density, fractions=(0.68, 0.95)):
    """Density thresholds whose super-level sets hold the given fractions of the mass
    (the highest-density credible regions), from a density on a uniform grid."""
    flat = np.sort(np.asarray(density).ravel())[::-1]
    cum = np.cumsum(flat) / flat.sum()
    return [float(flat[min(np.searchsorted(cum, f), flat.size - 1)]) for f in fractions]


def _kde_1d(x, grid):
    x = np.asarray(x, dtype=float)
    bw = np.std(x) * x.size ** (-0.2)  # Scott's rule (1-D)
    z = (grid[:, None] - x[None, :]) / bw
    return np.exp(-0.5 * z**2).sum(1) / (x.size * bw * np.sqrt(2 * np.pi))


def plot_posteriors(panels: dict, truth: tuple) -> plt.Figure:
    """Paper Fig. mcmc: smoothed 68% and 95% credible regions of (H0, Om) with both
    marginals and the truth, per configuration.

    `panels` maps a title to {label: Posterior} (e.g. sigma_tot and 2 d_L/rho, drawn as the
    paper's "simulation" and "2 d_L/rho" contours); `truth` is the fiducial (H0, Om).
    Regions: the highest-density sets of a Gaussian KDE (`kde_2d`) holding 68% and 95%.
    """
    n = len(panels)
    fig, axes = plt.subplots(
        2, 2 * n, figsize=(4.2 * n, 4.6), squeeze=False,
        gridspec_kw={"height_ratios": [1, 2.2], "width_ratios": [2.2, 1] * n},
    )  # fmt: skip
    colors = ("tab:red", "tab:blue", "tab:green")
    for col, (title, posts) in enumerate(panels.items()):
        ax_h, ax, ax_o = axes[0, 2 * col], axes[1, 2 * col], axes[1, 2 * col + 1]
        axes[0, 2 * col + 1].axis("off")
        for k, (label, post) in enumerate(posts.items()):
            s = post.samples.reshape(-1, 2)
            x, y, dens = kde_2d(s)
            lv = credible_levels(dens)
            ax.contour(x, y, dens.T, levels=sorted(lv), colors=colors[k], linewidths=(1.0, 1.6))
            ax_h.plot(x, _kde_1d(s[:, 0], x), color=colors[k],
                      label=rf"{label}: $H_0 = {post.mean[0]:.2f} \pm {post.std[0]:.2f}$")  # fmt: skip
            ax_o.plot(_kde_1d(s[:, 1], y), y, color=colors[k])
        ax.plot(*truth, "k+", ms=10)
        ax_h.axvline(truth[0], color="k", lw=0.6)
        ax_o.axhline(truth[1], color="k", lw=0.6)
        ax.set_xlabel(r"$H_0$ [km/s/Mpc]")
        ax.set_ylabel(r"$\Omega_m$")
        ax_h.set_title(title, fontsize=10)
        ax_h.legend(fontsize=6)
        ax_h.set_yticks([])
        ax_o.set_xticks([])
        ax_o.set_yticklabels([])
        ax_h.set_xlim(ax.get_xlim())
        ax_o.set_ylim(ax.get_ylim())
    fig.tight_layout()
    return fig


def plot_error_pairs(pairs: dict, z_hi: float = 5.0, labels=("solid", "dotted")) -> plt.Figure:
    """Instrumental sigma_dL/d_L in 10 z bins for pairs of catalogs of the same events
    (paper Figs. error_varied_v and error_v_iota_BD): solid the first, dotted the second.

    `pairs` maps a configuration label to (catalog_solid, catalog_dotted).
    """
    fig, ax = plt.subplots(figsize=(5.4, 4.0))
    edges = np.linspace(0.0, z_hi, 11)
    for k, (label, (solid, dotted)) in enumerate(pairs.items()):
        zc, a = binned_mean(solid.z, solid.sigma_inst / solid.dl, edges)
        _, b = binned_mean(dotted.z, dotted.sigma_inst / dotted.dl, edges)
        ax.plot(zc, a, "-", color=_COLORS[k], label=f"{label} ({labels[0]})")
        ax.plot(zc, b, ":", color=_COLORS[k], label=f"{label} ({labels[1]})")
    ax.set_xlabel("z")
    ax.set_ylabel(r"$\sigma_{\Delta d_L}/d_L$")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def plot_gp_panels(panels: dict) -> plt.Figure:
    """Paper Fig. GP: reconstructed H(z) with 1 and 2 sigma bands, the fiducial model and
    its +-10% range. `panels` maps a title to (HubbleReconstruction, model H on its grid)."""
    n = len(panels)
    cols = 2 if n > 1 else 1
    rows = (n + 1) // 2
    fig, axes = plt.subplots(rows, cols, figsize=(5.0 * cols, 3.6 * rows), squeeze=False)
    for ax, (title, (h, model)) in zip(axes.ravel(), panels.items(), strict=False):
        z, hz, s = np.asarray(h.z), np.asarray(h.H), np.asarray(h.sigma)
        ax.fill_between(z, hz - 2 * s, hz + 2 * s, color="tab:orange", alpha=0.25, label=r"$2\sigma$")
        ax.fill_between(z, hz - s, hz + s, color="tab:orange", alpha=0.5, label=r"$1\sigma$")
        ax.plot(z, hz, color="tab:red", lw=1, label="GP mean")
        ax.plot(z, model, color="tab:blue", lw=1.2, label=r"fiducial $\Lambda$CDM")
        ax.plot(z, 1.1 * model, "k--", lw=0.7, label=r"$\pm 10\%$")
        ax.plot(z, 0.9 * model, "k--", lw=0.7)
        ax.set_xlabel("z")
        ax.set_ylabel(r"$H(z)$ [km/s/Mpc]")
        ax.set_title(title, fontsize=10)
        ax.set_ylim(0, 2.0 * float(np.max(model)))
        ax.legend(fontsize=7, loc="upper left")
    for ax in axes.ravel()[n:]:
        ax.set_visible(False)
    fig.tight_layout()
    return fig


def plot_gw_vs_ohd(gw: dict, ohd_data: tuple, ohd: object) -> plt.Figure:
    """Paper Fig. GWvsOHD: OHD with error bars and the reconstructed H(z) means (top); the
    fractional errors sigma_H/H of every reconstruction (bottom). `gw` maps a label to a
    HubbleReconstruction; `ohd` is the OHD one."""
    fig, (top, bottom) = plt.subplots(
        2, 1, figsize=(5.4, 6.0), sharex=True, gridspec_kw={"height_ratios": [1.3, 1]}
    )
    z, hz, s = ohd_data
    top.errorbar(z, hz, yerr=s, fmt="o", ms=3, color="gray", lw=0.8, label="OHD (Yu+2018)")
    z_hi = float(np.max(np.asarray(ohd.z)))
    curves = {**gw, "OHD": ohd}
    for k, (label, h) in enumerate(curves.items()):
        zz, hh, ss = np.asarray(h.z), np.asarray(h.H), np.asarray(h.sigma)
        keep = zz <= z_hi
        color = "black" if label == "OHD" else _COLORS[k]
        top.plot(zz[keep], hh[keep], color=color, lw=1.2, label=label)
        bottom.plot(zz[keep], (ss / hh)[keep], color=color, lw=1.2, label=label)
    top.set_ylabel(r"$H(z)$ [km/s/Mpc]")
    top.legend(fontsize=7)
    bottom.set_yscale("log")
    bottom.set_xlabel("z")
    bottom.set_ylabel(r"$\sigma_H/H$")
    bottom.grid(alpha=0.3, which="both")
    fig.tight_layout()
    return fig


def plot_design_scan(x, sigma, slope, label: str, optimum: float | None = None, unit_scale=1.0) -> plt.Figure:
    """sigma(H0)/H0 along one design knob, with the autodiff gradient drawn as tangents.

    `x` in the knob's units, `slope` = d sigma/dx there; `unit_scale` converts x for the
    axis (e.g. 180/pi for degrees).
    """
    x, sigma, slope = (np.asarray(a, dtype=float) for a in (x, sigma, slope))
    fig, ax = plt.subplots(figsize=(5.5, 3.8))
    ax.plot(x * unit_scale, 100 * sigma, "o-", color="C0", ms=4, label="forecast")
    half = 0.35 * (x[1] - x[0]) if x.size > 1 else 0.1
    for xi, si, gi in zip(x, sigma, slope, strict=True):
        dx = np.array([-half, half])
        ax.plot((xi + dx) * unit_scale, 100 * (si + gi * dx), color="C3", lw=1.2)
    ax.plot([], [], color="C3", label="jax.grad tangent")
    if optimum is not None:
        ax.axvline(optimum * unit_scale, color="k", ls="--", lw=1, label="optimiser")
    ax.set_xlabel(label)
    ax.set_ylabel(r"$\sigma(H_0)/H_0$ [%]")
    ax.legend(frameon=False)
    fig.tight_layout()
    return fig
