"""What a referee asks of the forecast beyond the paper: the whole error budget, sky areas
and detector duty cycles, as one stage of `reproduce` and its REPORT.md sections.

* Error budget: catalogs A-D with the paper's budget (lensing alone) against the same
  events with v_p = 500 km/s and sigma_z = 1e-4 added (`ErrorBudget.full`; the same
  noise deviates, so only the errors change), and against the "-realistic" presets (that
  budget and every detector on 85% of the time: new catalogs, the SNRs change).
* Sky areas: isotropically inclined sources on ET and ET+CE, every detector on and at 85%,
  each event's 90% area from its full Fisher matrix with every other parameter free
  (`sky_area`), and the detections per year below 1, 10 and 100 deg^2 at the local rate
  `SKY_LOCAL_RATE`.
* Beyond the Fisher matrix: each A-D event's error against the exact (d_L, v) posterior of
  its own Fisher block, and sigma(H0) rerun with the exact errors (`pipeline.exact_check`).

The smoke run (`--fast`) makes only what needs no new catalog: the realistic twins and the
sky areas compile per-detector and 9x9 Fisher programs, ~25 s of a cold 60 s budget.
"""

import jax
import numpy as np

from jaxsiren.analysis.inference import fisher_sigmas
from jaxsiren.analysis.rates import bns_rate_per_yr
from jaxsiren.gw.duty_cycle import with_duty_cycle
from jaxsiren.sirens.catalog import Catalog, simulate_catalog
from jaxsiren.sirens.distance_errors import FISHER_TOLERANCE
from jaxsiren.sirens.error_budget import ErrorBudget, total_error
from jaxsiren.sirens.priors import FlatPrior
from jaxsiren.study import pipeline
from jaxsiren.study.assemble import cosmology_of, network_of, population_of
from jaxsiren.study.config import REALISTIC_DUTY_CYCLE, Configuration, preset

WHOLE_SKY_DEG2 = 4 * np.pi * (180 / np.pi) ** 2
"""41,253 deg^2: a Fisher area beyond it means the Fisher matrix does not localise."""

SKY_LOCAL_RATE = 300.0
"""Local BNS rate [Gpc^-3 yr^-1] of the sky-area counts: the fiducial of
`jaxsiren.analysis.rates.DEFAULT_LOCAL_RATE` (Nitz & Dal Canton 2021)."""
SKY_NETWORKS = ("ET", "ET+CE")


def budget_comparison(
    cat: Catalog, cfg: Configuration, realistic: Catalog | None = None, cfg_realistic=None
) -> dict:
    """sigma(H0)/H0, sigma(Om) and the events for 1% on H0 of one paper catalog under its
    own budget, under the full budget on the same events, and of its "-realistic" twin
    (`cfg_realistic`'s catalog `realistic`; None: no twin)."""
    cosmo = cosmology_of(cfg)
    e = ErrorBudget.full().errors(cosmo, cat.z, cat.dl)
    full = np.asarray(total_error(cat.sigma_tot, e.peculiar_velocity, e.redshift))
    rows = [("paper budget", cat, cat.sigma_tot), ("full budget", cat, full)]
    if realistic is not None:
        rows.append(("realistic", realistic, realistic.sigma_tot))
    out = {}
    for label, c, sigma in rows:
        s = np.asarray(fisher_sigmas(cosmo, c.z, sigma))
        rel = float(s[0] / cfg.H0)
        out[label] = {
            "sigma_H0_over_H0": rel,
            "sigma_Om": float(s[1]),
            "n_for_1pct": len(c.z) * (rel / 0.01) ** 2,
        }
        if label != "full budget":
            out[label]["acceptance_rate"] = c.acceptance_rate
    out["mean_sigma_pv_over_dl"] = float(np.mean(np.asarray(e.peculiar_velocity) / cat.dl))
    out["exact"] = pipeline.exact_check(cat, cfg)
    return out


def sky_catalog(net_name: str, duty_cycle: float | None, n_events: int, seed: int) -> Catalog:
    """Isotropically inclined BNS on `net_name` with 90% sky areas (the paper's population,
    cosmology and threshold; the analysis prior does not enter the areas)."""
    cfg = preset("B" if net_name == "ET+CE" else "D")
    net = network_of(cfg)
    net = net if duty_cycle is None else with_duty_cycle(net, duty_cycle)
    return simulate_catalog(
        jax.random.key(seed),
        network=net,
        population=population_of(cfg),
        prior=FlatPrior(),
        inclination=FlatPrior(),
        cosmo=cosmology_of(cfg),
        snr_threshold=cfg.threshold,
        n_events=n_events,
        sky_areas=True,
    )


def sky_summary(cat: Catalog) -> dict:
    """Quantiles and fractions below 1, 10, 100 deg^2 of a sky catalog, and the counts per
    year: all-sky BNS rate at `SKY_LOCAL_RATE` x acceptance x fraction."""
    cfg = preset("B")
    rate = float(bns_rate_per_yr(cosmology_of(cfg), population_of(cfg), SKY_LOCAL_RATE))
    detected = rate * cat.acceptance_rate
    summary = pipeline.sky_area_summary(cat)
    below = summary["omega90_fraction_below_deg2"]
    return {
        **summary,
        "acceptance_rate": cat.acceptance_rate,
        "detected_per_yr": detected,
        "per_yr_below_deg2": {k: detected * f for k, f in below.items()},
        "median_z": float(np.median(cat.z)),
    }


def run_stage(
    cats: dict, cfg_of, store, report, *, seed: int, realistic: bool, n_sky: int, duty_cycles
) -> dict:
    """The stage: budget comparisons of A-D (their catalogs in `cats`, `cfg_of(name)` the
    run's configuration of a preset), with their "-realistic" twins if `realistic`, and
    sky areas of `n_sky` events per network and each of `duty_cycles` (None: always on;
    `n_sky` 0: no sky areas). `store(name, fn)` keeps each unit of work."""
    out = {"budget": {}, "sky": {}}
    names = ("A", "B", "C", "D")
    sky = [(n, d) for n in SKY_NETWORKS for d in duty_cycles] if n_sky else []
    total = len(names) + len(sky)
    for i, k in enumerate(names):
        report("referee", i, total)
        cr = cfg_of(f"{k}-realistic")
        twin = store(f"catalog_{k}-realistic", lambda cr=cr: pipeline.simulate(cr)) if realistic else None
        out["budget"][k] = budget_comparison(cats[k], cfg_of(k), twin, cr)
    for j, (net_name, duty) in enumerate(sky, start=len(names)):
        report("referee", j, total)
        label = f"{net_name}, {'always on' if duty is None else f'{duty:.0%} duty cycle'}"
        cat = store(f"sky_{net_name}_{duty}", lambda n=net_name, d=duty: sky_catalog(n, d, n_sky, seed))
        out["sky"][label] = sky_summary(cat)
    report("referee", total, total)
    return out


def render(ref: dict | None) -> list[str]:
    """REPORT.md lines of the stage (nothing for results without it)."""
    if not ref:
        return []
    lines = [
        "",
        "## Error budget beyond the paper (Fisher, all events)",
        "",
        "Paper budget: sigma_inst and lensing. Full budget: the same events and noise deviates, "
        "with a host peculiar velocity of 500 km/s (Hui & Greene 2006 form) and a spectroscopic "
        "redshift error of 1e-4 added in quadrature. Realistic: new catalogs with the full budget "
        f"and every detector on {REALISTIC_DUTY_CYCLE:.0%} of the time, independently (the same "
        "number of events).",
        "",
        "| config | budget | sigma(H0)/H0 | sigma(Om) | events for 1% on H0 | acceptance |",
        "|---|---|---|---|---|---|",
    ]
    for k, e in ref["budget"].items():
        for label in ("paper budget", "full budget", "realistic"):
            if label not in e:
                continue
            b = e[label]
            acc = f"{b['acceptance_rate']:.3f}" if "acceptance_rate" in b else "(same events)"
            lines.append(f"| {k} | {label} | {b['sigma_H0_over_H0']:.4%} | {b['sigma_Om']:.4f} | "
                         f"{b['n_for_1pct']:.0f} | {acc} |")  # fmt: skip
    if not any("realistic" in e for e in ref["budget"].values()):
        lines += ["", "The realistic catalogs and the sky areas are made by the full run (not `--fast`)."]
    if all("exact" in e for e in ref["budget"].values()):
        lines += _exact_table(ref["budget"])
    return lines + (_sky_table(ref["sky"]) if ref["sky"] else [])


def _exact_table(budget: dict) -> list[str]:
    """The Fisher errors of A-D against the exact posterior's (`pipeline.exact_check`)."""
    lines = [
        "",
        "## The Fisher errors against the exact posterior (paper budget, same events)",
        "",
        "Each event's d_L error as the paper computes it (Fisher block and the GRB prior) "
        "against the exact (d_L, v) posterior of the same block (`distance_error(..., "
        'method="exact")`, a comoving-volume d_L prior): their ratio, the events where it is '
        f"off by more than {FISHER_TOLERANCE:.0%} (`FISHER_TOLERANCE`), and sigma(H0)/H0 "
        "rerun with the exact errors.",
        "",
        "| config | Fisher / exact 5% / 50% / 95% | beyond tolerance | sigma(H0)/H0 Fisher "
        "| sigma(H0)/H0 exact | left out (sigma_dL/d_L >= 1) |",
        "|---|---|---|---|---|---|",
    ]
    for k, e in budget.items():
        x = e["exact"]
        q = " / ".join(f"{x['ratio_quantiles'][c]:.3f}" for c in ("0.05", "0.5", "0.95"))
        lines.append(
            f"| {k} | {q} | {x['n_beyond_tolerance']} of {x['n_events']} | "
            f"{e['paper budget']['sigma_H0_over_H0']:.4%} | {_pct(x['sigma_H0_over_H0_exact'])} | "
            f"{x['n_uninformative']} |"
        )
    return lines


def _sky_table(sky: dict) -> list[str]:
    """The Omega_90 distributions and the detections per year below 1, 10 and 100 deg^2."""
    lines = [
        "",
        "## Sky localisation: 90% areas from the full Fisher matrix",
        "",
        "Isotropically inclined BNS of the paper's population above the paper's SNR thresholds; "
        "every parameter but the sky free. Per year: the all-sky rate at a local rate of "
        f"{SKY_LOCAL_RATE:g} Gpc^-3 yr^-1 (Nitz & Dal Canton 2021) x acceptance x fraction. "
        "An area beyond the whole sky (41,253 deg^2) is one the Fisher matrix cannot localise: "
        "there the Gaussian fails, and only its order of magnitude means anything.",
        "",
        "| network | events | Omega_90 10% / 50% / 90% [deg^2] | detected per yr "
        "| per yr < 1 / 10 / 100 deg^2 |",
        "|---|---|---|---|---|",
    ]
    for label, s in sky.items():
        q = s["omega90_deg2_quantiles"]
        n = s["per_yr_below_deg2"]
        areas = " / ".join(_area(q[k]) for k in ("0.1", "0.5", "0.9"))
        counts = f"{n['1']:.3g} / {n['10']:.3g} / {n['100']:.3g}"
        lines.append(
            f"| {label} | median z {s['median_z']:.2f} | {areas} | {s['detected_per_yr']:.3g} | {counts} |"
        )
    return lines


def _pct(x: float) -> str:
    return f"{x:.4%}" if np.isfinite(x) else "- (under 2 events)"


def _area(x: float) -> str:
    return f"{x:.3g}" if x < WHOLE_SKY_DEG2 else "> whole sky"


__all__ = ["SKY_LOCAL_RATE", "budget_comparison", "render", "run_stage", "sky_catalog", "sky_summary"]
