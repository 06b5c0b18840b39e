"""Four design studies the paper could not do, as one run (`jaxsiren design --preset`).

1. The sigma_v requirement: sigma(H0)/H0 and its derivative against sigma_v for ET and
   ET+CE (configurations D and B), and the sigma_v a target precision needs.
2. The best orientation (and site, within a box) of CE-AUS for configuration B: the
   optimiser's optimum beside a brute-force grid scan in gamma, with autodiff tangents.
3. ET as a triangle or as two L's (aligned, 45 deg) at the candidate sites, with and
   without the two CE.
4. Which detector's noise matters most: d sigma(H0)/d ln a_k for every detector of B.

Each study runs twice: (a) at the paper's fixed catalog of 1,000 detected events, and (b)
after `PER_YEAR_YEARS` of observing, the catalog then the events that time brings
(`Design.observing_years`): a network is bought for a time, and one that detects more
sources gets more events. The chance that a detected merger is a bright siren is a stated
leaf, `counterpart_fraction`, calibrated once so that ET+CE (configuration B) sees
`JOINT_PER_YR_ET_CE` events a year and held the same for every network (our assumption).

Every number comes from `jaxsiren.study.design.forecast` on a fixed population sample (its
size is in the report); nothing is tabulated by hand.
"""

import math

import jax
import numpy as np

from jaxsiren.study.config import preset
from jaxsiren.study.design import DEFAULT_TAU, Design, forecast, forecast_gradient, population_sample
from jaxsiren.study.optimise import optimise, parse_knobs, scan, sigma_v_for

NETWORK_STUDY = (
    "ET-Sardinia",
    "ET-Meuse-Rhine",
    "ET-2L",
    "ET-2L-45",
    "ET-Sardinia+CE",
    "ET-Meuse-Rhine+CE",
    "ET-2L+CE",
    "ET-2L-45+CE",
)
SIGMA_V_TARGET = 0.005
PER_YEAR_YEARS = 1.0
JOINT_PER_YR_ET_CE = 90.7
"""GW + short-GRB joint detections per year of ET+CE with a THESEUS-like satellite: 907 in
10 years (Belgacem et al. 2019, JCAP 08, 015, as the paper cites it in Sec. 2.4 for its
1,000-event catalogs)."""


def _sample(cfg, n, seed):
    return population_sample(cfg, jax.random.key(seed), n)


def _design(cfg, per_year: dict | None) -> Design:
    """The configuration's design at fixed N (`per_year` None) or per year (`per_year` =
    {"years": T, "counterpart_fraction": f})."""
    if per_year is None:
        return Design.from_config(cfg)
    years, fraction = per_year["years"], per_year["fraction"]
    return Design.from_config(cfg, observing_years=years, counterpart_fraction=fraction)


def per_year_settings(n_sources: int, seed: int = 0) -> dict:
    """{"years", "fraction"}: the counterpart fraction that gives configuration B
    `JOINT_PER_YR_ET_CE` bright sirens in a year, and the years of the studies."""
    cfg = preset("B")
    one = Design.from_config(cfg, observing_years=1.0, counterpart_fraction=1.0)
    detected = float(forecast(one, _sample(cfg, n_sources, seed)).n_events)
    return {"years": PER_YEAR_YEARS, "fraction": JOINT_PER_YR_ET_CE / detected, "detected_per_yr_B": detected}


def sigma_v_requirement(
    n_sources: int, seed: int = 0, n_grid: int = 9, target: float = SIGMA_V_TARGET, per_year=None
):
    out = {}
    grid = np.geomspace(1e-3, 0.2, n_grid)
    for label, name in (("ET+CE", "B"), ("ET", "D")):
        cfg = preset(name)
        design, sample = _design(cfg, per_year), _sample(cfg, n_sources, seed)
        (knob,) = parse_knobs(design, "sigma_v")
        sig, slope = scan(design, sample, knob, grid)
        out[label] = {
            "sigma_v": grid.tolist(),
            "sigma_H0_over_H0": sig.tolist(),
            "slope": slope.tolist(),
            "root": sigma_v_for(design, sample, target),
        }
    return out


def ce_aus_orientation(
    n_sources: int, seed: int = 0, n_grid: int = 13, box_deg: float = 5.0, starts: int = 2, per_year=None
):
    cfg = preset("B")
    design, sample = _design(cfg, per_year), _sample(cfg, n_sources, seed)
    knobs = parse_knobs(design, "gamma:CE-AUS,lat:CE-AUS,lon:CE-AUS", box_deg=box_deg)
    opt = optimise(design, sample, knobs, n_starts=starts)
    gamma = knobs[0]
    grid = np.linspace(gamma.lo, gamma.hi, n_grid)
    sig, slope = scan(design, sample, gamma, grid)  # at the paper's site
    g_only = optimise(design, sample, (gamma,), n_starts=starts)
    return {
        "optimum": opt,
        "gamma_only": g_only,
        "scan": {"gamma": grid.tolist(), "sigma": sig.tolist(), "slope": slope.tolist()},
        "grid_spacing_deg": math.degrees(grid[1] - grid[0]),
        "grid_best_deg": math.degrees(grid[int(np.argmin(sig))]),
        "paper_gamma_deg": math.degrees(float(gamma.get(design))),
    }


def et_geometries(n_sources: int, seed: int = 0, per_year=None):
    rows = {}
    for net in NETWORK_STUDY:
        cfg = preset("B" if "CE" in net else "D").replace(network=net, snr_threshold=None)
        f = forecast(_design(cfg, per_year), _sample(cfg, n_sources, seed))
        rows[net] = {
            "n_events": float(f.n_events),
            "snr_threshold": cfg.threshold,
            "detected_fraction": float(f.detected_fraction),
            "mean_sigma_dl_over_dl": float(f.mean_sigma_dl_over_dl),
            "sigma_H0_over_H0": float(f.sigma_H0_over_H0),
            "sigma_Om": float(f.sigma_Om),
        }
    return rows


def noise_importance(n_sources: int, seed: int = 0, per_year=None):
    cfg = preset("B")
    design, sample = _design(cfg, per_year), _sample(cfg, n_sources, seed)
    value, grad = forecast_gradient(design, sample)
    return {
        "sigma_H0_over_H0": float(value.sigma_H0_over_H0),
        "dsigma_dln_a": {
            d.name: float(g.noise_scale) * float(d.noise_scale)
            for d, g in zip(design.network.detectors, grad.network.detectors, strict=True)
        },
    }


def run_studies(*, fast: bool = False, seed: int = 0) -> dict:
    """All four studies at fixed N and per year; `fast` uses 512 sources per sample (else
    2048) and coarser grids."""
    n = 512 if fast else 2048
    per_year = per_year_settings(n, seed)
    out = {"n_sources": n, "seed": seed, "tau": DEFAULT_TAU, "per_year_settings": per_year}
    for tag, py in (("fixed_n", None), ("per_year", per_year)):
        out[tag] = {
            "sigma_v_requirement": sigma_v_requirement(n, seed, n_grid=5 if fast else 9, per_year=py),
            "ce_aus_orientation": ce_aus_orientation(n, seed, n_grid=7 if fast else 13, per_year=py),
            "et_geometries": et_geometries(n, seed, per_year=py),
            "noise_importance": noise_importance(n, seed, per_year=py),
        }
    return out


def render_studies(r: dict) -> str:
    """The studies as Markdown, fixed N then per year (figures referenced by file name)."""
    py = r["per_year_settings"]
    lines = [
        f"# Design studies ({r['n_sources']} sources per sample, seed {r['seed']}, tau = {r['tau']})",
        "",
        "Every study twice. **(a) Fixed N**: a catalog of 1,000 detected events whatever the "
        "network (the paper's convention). **(b) Per year**: the catalog is the bright sirens "
        f"of {py['years']:g} year of observing at a local rate of 300 Gpc^-3 yr^-1, N = rate x "
        "time x detected fraction x counterpart fraction, so a network that detects more sources "
        f"gets more events. The counterpart fraction, {py['fraction']:.3e}, is our assumption: "
        f"configuration B detects {py['detected_per_yr_B']:.4g} of the population's mergers a year, "
        f"and the fraction makes that {JOINT_PER_YR_ET_CE:g} bright sirens, Belgacem et al. 2019's "
        "907 in 10 years with a THESEUS-like satellite (the paper's Sec. 2.4); it is the same for "
        "every network. Both parts use the paper's presets (B, D: lensing alone, detectors always "
        "on), so (a) and (b) differ only in N.",
        "",
    ]
    parts = (("fixed_n", "(a) Fixed N = 1,000 events"), ("per_year", f"(b) After {py['years']:g} year"))
    for tag, title in parts:
        lines += [f"# {title}", ""] + _render_part(r[tag], FIGURES[tag]) + [""]
    return "\n".join(lines)


FIGURES = {"fixed_n": "ce_aus_gamma", "per_year": "ce_aus_gamma_per_year"}
"""The file name (no suffix) of each part's CE-AUS scan figure."""


def _render_part(r: dict, figure: str) -> list[str]:
    pct = lambda x: f"{100 * x:.3f}%"  # noqa: E731
    lines = [
        "## 1. The sigma_v requirement",
        "",
        "| network | sigma_v | sigma(H0)/H0 | d sigma(H0)/H0 / d sigma_v |",
        "|---|---|---|---|",
    ]
    for net, s in r["sigma_v_requirement"].items():
        for sv, v, g in zip(s["sigma_v"], s["sigma_H0_over_H0"], s["slope"], strict=True):
            lines.append(f"| {net} | {sv:.4g} | {pct(v)} | {g:.4g} |")
    lines.append("")
    for net, s in r["sigma_v_requirement"].items():
        root = s["root"]
        lo, hi = root["reachable"]
        if math.isfinite(root["sigma_v"]):
            lines.append(
                f"* {net}: sigma(H0)/H0 = {pct(root['target'])} needs sigma_v = {root['sigma_v']:.4g} "
                f"(optimistix bisection; d sigma/d sigma_v there {root['dsigma_dsigma_v']:.4g})."
            )
        else:
            lines.append(
                f"* {net}: sigma(H0)/H0 = {pct(root['target'])} is out of reach: sigma_v from 1e-4 to 0.5 "
                f"gives {pct(lo)} to {pct(hi)} with this catalog size."
            )
    o = r["ce_aus_orientation"]
    best, g_only = o["optimum"]["best"], o["gamma_only"]["best"]
    lines += [
        "",
        "## 2. Orientation and site of CE-AUS (configuration B)",
        "",
        f"* gamma alone: optimiser {math.degrees(g_only['optimum'][0]):.2f} deg, grid minimum "
        f"{o['grid_best_deg']:.2f} deg (spacing {o['grid_spacing_deg']:.2f} deg); the paper's "
        f"{o['paper_gamma_deg']:.1f} deg gives {pct(o['optimum']['initial_sigma_H0_over_H0'])}, the optimum "
        f"{pct(g_only['sigma_H0_over_H0'])}.",
        f"* gamma, latitude and longitude (box +-5 deg): gamma {math.degrees(best['optimum'][0]):.2f} deg, "
        f"lat {math.degrees(best['optimum'][1]):.2f} deg, lon {math.degrees(best['optimum'][2]):.2f} deg, "
        f"sigma(H0)/H0 = {pct(best['sigma_H0_over_H0'])}.",
        "",
        f"![gamma scan]({figure}.png)",
        "",
        "## 3. ET geometry, with and without CE",
        "",
        "| network | rho_th | detected | events | <sigma_dL/dL> | sigma(H0)/H0 | sigma(Om) |",
        "|---|---|---|---|---|---|---|",
    ]
    for net, e in r["et_geometries"].items():
        lines.append(
            f"| {net} | {e['snr_threshold']:g} | {e['detected_fraction']:.1%} | {e['n_events']:.4g} | "
            f"{e['mean_sigma_dl_over_dl']:.4f} | {pct(e['sigma_H0_over_H0'])} | {e['sigma_Om']:.4f} |"
        )
    ni = r["noise_importance"]
    lines += [
        "",
        "## 4. Which detector's noise matters (configuration B)",
        "",
        f"sigma(H0)/H0 = {pct(ni['sigma_H0_over_H0'])}; d sigma(H0)/H0 / d ln a_k (a_k the noise amplitude; "
        "x 0.01 = change for 1% more noise):",
        "",
        "| detector | d sigma / d ln a |",
        "|---|---|",
    ]
    for name, g in ni["dsigma_dln_a"].items():
        lines.append(f"| {name} | {g:.3e} |")
    return lines
