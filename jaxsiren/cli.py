"""The `jaxsiren` command: reproduce the paper, or run its stages one by one.

    jaxsiren reproduce [--out DIR] [--fast] [--seed S] [--resume]
    jaxsiren simulate CONFIG.toml|A|B|C|D|<preset> [--out FILE|DIR] [--events N] [--seed S] [--part-size P]
    jaxsiren fit CATALOG [--out FILE]
    jaxsiren gp CATALOG [--out DIR]
    jaxsiren plot CATALOG [--out DIR]
    jaxsiren design CONFIG.toml|<preset> [--free gamma:CE-AUS,lat:CE-AUS,...] [--sigma-v-for 0.005]
    jaxsiren design --preset [--fast] [--out DIR]     (the four worked design studies)
    jaxsiren rates --network ET+CE --instrument THESEUS-XGIS [--jet NAME] [--json]

Bad input ends with a one-line error and exit status 2 (``--debug`` shows the traceback).

Many hosts: ``jaxsiren --distributed [--coordinator HOST:PORT --num-processes N
--process-id I] simulate|reproduce ...`` on every process (or a launcher that JAX detects,
e.g. Slurm's srun, with no further options). Each process computes its share of the
events (`jaxsiren._chunks`), every process holds the gathered results, and only
process 0 prints and writes files.
"""

import argparse
import contextlib
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

STREAM_ABOVE = 100_000
WAVEFORM_HELP = (
    "the waveform model: TaylorF2 (the paper's), or ripple's IMRPhenomD, IMRPhenomXAS or IMRPhenomD_NRTidalv2"
)
"""Catalogs larger than this are streamed to a folder (`jaxsiren.sirens.stream`) by default."""


def _progress_bars(quiet: bool):
    """A progress(stage, i, n) callback drawing one tqdm bar per stage."""
    from tqdm import tqdm

    bars = {}

    def progress(stage, i, n):
        if quiet:
            return
        if stage not in bars:
            for b in bars.values():
                b.close()
            bars[stage] = tqdm(total=n, desc=f"{stage:>9}", unit="step", leave=False, file=sys.stderr)
        bars[stage].n = i
        bars[stage].refresh()

    return progress, bars


def _configuration(target: str):
    from jaxsiren.study.config import PRESETS, load_configuration, preset

    if target in PRESETS:
        return preset(target)
    path = Path(target)
    if path.suffix == ".toml":
        if not path.is_file():
            raise FileNotFoundError(f"no configuration file {path}")
        return load_configuration(path)
    raise ValueError(f"unknown configuration {target!r}: give a .toml file or one of {sorted(PRESETS)}")


def _catalog_and_config(path: str):
    from jaxsiren.sirens.catalog_io import read_catalog
    from jaxsiren.study.config import Configuration

    cat = read_catalog(path)
    cfg = cat.metadata.get("configuration")
    if not isinstance(cfg, dict):
        raise ValueError(f"catalog {path} carries no configuration in its metadata")
    return cat, Configuration.from_dict(cfg)


def cmd_reproduce(args, say):
    from jaxsiren.study.report import reproduce

    out = Path(args.out)
    progress, bars = _progress_bars(args.quiet)
    t0 = time.perf_counter()
    res = reproduce(out, fast=args.fast, seed=args.seed, progress=progress, resume=args.resume)
    for b in bars.values():
        b.close()
    for stage, s in res["wall_time_s"].items():
        say(f"{stage:>9}: {s:.1f} s")
    a = res["catalogs"]
    say(
        "sigma(H0)/H0 = "
        + ", ".join(f"{k} {v['sigma_H0_over_H0']:.2%}" for k, v in a.items())
        + f"; report in {out / 'REPORT.md'} ({time.perf_counter() - t0:.0f} s)"
    )


def cmd_simulate(args, say):
    from tqdm import tqdm

    from jaxsiren.sirens.catalog_io import write_catalog
    from jaxsiren.study import pipeline

    cfg = _configuration(args.target)
    if args.events is not None:
        cfg = cfg.replace(n_events=args.events)
    if args.seed is not None:
        cfg = cfg.replace(seed=args.seed)
    if args.waveform is not None:
        cfg = cfg.replace(waveform=args.waveform)
    streamed = args.part_size is not None or cfg.n_events > STREAM_ABOVE
    out = Path(args.out or (f"{cfg.name}-stream" if streamed else f"{cfg.name}.csv"))
    if out.suffix in (".csv", ".npz"):
        if args.part_size is not None:
            raise ValueError(f"--part-size streams into a folder; --out {out} is a file name")
    else:
        streamed = True
    bar = tqdm(total=cfg.n_events, desc="detected", disable=args.quiet, leave=False, file=sys.stderr)

    def progress(n, drawn):
        bar.n = n
        bar.set_postfix(drawn=drawn)
        bar.refresh()

    t0 = time.perf_counter()
    if streamed:
        part_size = pipeline.DEFAULT_PART_SIZE if args.part_size is None else args.part_size
        cat = pipeline.simulate_stream(cfg, out, part_size=part_size, progress=progress)
        mean = float(np.mean(cat.column("snr")))
        std = float(np.std(cat.column("snr")))
    else:
        cat = pipeline.simulate(cfg, progress=progress)
        write_catalog(cat, out)  # process 0 only, under --distributed
        mean, std = cat.snr_stats()
    bar.close()
    fit = pipeline.fisher_summary(cat, cfg)
    sky = pipeline.sky_area_summary(cat)
    if args.json:
        summary = {
            "configuration": cfg.name,
            "n_events": len(cat),
            "n_drawn": cat.n_drawn,
            "snr_mean": mean,
            **fit,
            **sky,
            "out": str(out),
        }
        say(json.dumps(summary))
        return
    where = ""
    if sky:
        q = sky["omega90_deg2_quantiles"]
        where = f"Omega_90 median {q['0.5']:.3g} deg^2 (10-90%: {q['0.1']:.3g}-{q['0.9']:.3g}), "
    say(
        f"{cfg.name}: {len(cat)} events, acceptance {cat.acceptance_rate:.1%}, SNR {mean:.2f} ± {std:.2f}, "
        f"Fisher sigma(H0)/H0 {fit['sigma_H0_over_H0']:.3%}, {where}{time.perf_counter() - t0:.1f} s -> {out}"
    )


def cmd_fit(args, say):
    from jaxsiren.study import pipeline

    cat, cfg = _catalog_and_config(args.catalog)
    res = pipeline.lcdm_analysis(cat, cfg)
    summary = {
        "sigma_H0_over_H0": res["sigma_H0_over_H0"],
        "sigma_Om": res["sigma_Om"],
        "n_events_for_1pct_H0": [res["n_events_for_1pct_H0"], res["n_events_for_1pct_H0_scatter"]],
    }
    for label in ("mcmc", "mcmc_sigma0"):
        post = res[label]
        summary[label] = {
            "converged": post.converged,
            "rhat": post.rhat.tolist(),
            "ess": post.ess.tolist(),
            **(
                {n: [float(post.mean[i]), float(post.std[i])] for i, n in enumerate(post.names)}
                if post.converged
                else {}
            ),
        }
    out = Path(args.out or Path(args.catalog).with_suffix("").as_posix() + "_fit.json")
    out.write_text(json.dumps(summary, indent=1))
    mc = summary["mcmc"]
    h0 = (
        f"H0 = {mc['H0'][0]:.2f} ± {mc['H0'][1]:.2f}"
        if mc["converged"]
        else "NUTS not converged (R-hat > 1.01)"
    )
    fisher = f"Fisher sigma(H0)/H0 = {summary['sigma_H0_over_H0']:.3%}, sigma(Om) = {summary['sigma_Om']:.4f}"
    say(f"{fisher}; {h0} -> {out}")


def cmd_gp(args, say):
    from jaxsiren.study import pipeline, plotting

    cat, cfg = _catalog_and_config(args.catalog)
    res = pipeline.gp_analysis(cat, cfg)
    out = Path(args.out)
    files = plotting.save(
        plotting.plot_gp_panels({cfg.name: (res["hubble"], res["model"])}), out / f"{cfg.name}_gp"
    )
    h = res["hubble"]
    table = {"z": h.z.tolist(), "H": h.H.tolist(), "sigma_H": h.sigma.tolist(), "z_10pct": res["gp_z_10pct"]}
    (out / f"{cfg.name}_gp.json").write_text(json.dumps(table))
    say(f"H(z) to 10% up to z = {res['gp_z_10pct']:.2f} -> {files[0]}")


def cmd_validate_fisher(args, say):
    from jaxsiren._io import atomic_write
    from jaxsiren.study import validate

    cat, cfg = _catalog_and_config(args.catalog)
    nuts = {"n_warmup": args.warmup, "n_samples": args.samples}
    rows = validate.validate_catalog(cat, cfg, args.events, args.seed, **nuts)
    say("\n".join(validate.render(rows)))
    if args.out:
        text = json.dumps([validate.as_dict(c) for c in rows], indent=1).encode()
        atomic_write(Path(args.out), lambda f: f.write(text))
        say(f"-> {args.out}")


def cmd_plot(args, say):
    import numpy as np

    from jaxsiren.study import pipeline, plotting

    cat, cfg = _catalog_and_config(args.catalog)
    out = Path(args.out)
    z = np.linspace(0, 5, 200)
    name = cfg.name
    files = []
    files += plotting.save(
        plotting.plot_redshift_distributions({name: {name: cat}}, pipeline.theory_redshift_curve(cfg)),
        out / f"{name}_z",
    )
    files += plotting.save(
        plotting.plot_error_z({name: ({name: cat}, float(np.max(cat.z)))}, (z, pipeline.lensing_curve(z))),
        out / f"{name}_error_z",
    )
    fid = {name: (z, pipeline.fiducial_distance_curve(cfg, z))}
    files += plotting.save(plotting.plot_mock_data({name: (cat, 4.0)}, fid), out / f"{name}_mock_data")
    say("wrote " + ", ".join(str(f) for f in files if f.suffix == ".png"))


def cmd_design(args, say):
    import math

    import jax
    import numpy as np

    from jaxsiren._io import atomic_write
    from jaxsiren.study import design as dz
    from jaxsiren.study import optimise, plotting

    out = Path(args.out)
    if args.preset:
        return _design_studies(args, say, out)
    if args.target is None:
        raise ValueError("design: give a configuration (a preset or a TOML file), or --preset")
    cfg = _configuration(args.target)
    if args.seed is not None:
        cfg = cfg.replace(seed=args.seed)
    if args.waveform is not None:
        cfg = cfg.replace(waveform=args.waveform)
    if args.free is None and args.sigma_v_for is None:
        raise ValueError("design: give --free KNOBS and/or --sigma-v-for TARGET")
    if out.exists() and not out.is_dir():
        raise NotADirectoryError(f"output directory {out} is a file")
    design = dz.Design.from_config(
        cfg, observing_years=args.per_year, counterpart_fraction=args.counterpart_fraction
    )
    # Knobs are checked before anything is computed: a misspelt one costs no forecast.
    knobs = optimise.parse_knobs(design, args.free, box_deg=args.box_deg) if args.free else ()
    # Per year with a counterpart model: the GRB-selected events are nearby and rare, so the
    # sample is drawn from the joint rates' tilted proposal (`population_sample`).
    tilt = args.per_year is not None and design.counterpart is not None
    sample = dz.population_sample(cfg, jax.random.key(cfg.seed), int(args.n_sources), tilt=tilt)
    res = {"configuration": cfg.to_dict(), "n_sources": int(args.n_sources), "tau": dz.DEFAULT_TAU}
    base = dz.forecast(design, sample)
    res["initial"] = {
        "sigma_H0_over_H0": float(base.sigma_H0_over_H0),
        "sigma_Om": float(base.sigma_Om),
        "n_events": float(base.n_events),
    }
    size = (
        f"{args.per_year:g} yr of observing ({res['initial']['n_events']:.4g} bright sirens expected)"
        if args.per_year is not None
        else f"{cfg.n_events} events"
    )
    lines = [
        f"# Design study: {cfg.name} ({cfg.network_name})",
        "",
        f"{args.n_sources} sources (seed {cfg.seed}), smooth selection tau = {dz.DEFAULT_TAU}, {size}; "
        f"initial sigma(H0)/H0 = {res['initial']['sigma_H0_over_H0']:.4%}.",
        "",
    ]
    figures = []
    if knobs:
        opt = optimise.optimise(design, sample, knobs, n_starts=args.starts)
        res["optimum"] = opt
        best = opt["best"]
        lines += ["| knob | box | optimum |", "|---|---|---|"]
        for k, x in zip(knobs, best["optimum"], strict=True):
            deg = k.path[-1] in ("gamma", "latitude", "longitude")
            f = (lambda v: f"{math.degrees(v):.2f} deg") if deg else (lambda v: f"{v:.4g}")
            lines.append(f"| {k.name} | [{f(k.lo)}, {f(k.hi)}] | {f(x)} |")
        gain = f"{opt['initial_sigma_H0_over_H0']:.4%} -> {best['sigma_H0_over_H0']:.4%}"
        lines += ["", f"sigma(H0)/H0: {gain} (best of {len(opt['runs'])} starts).", ""]
        at_best = optimise.with_values(design, knobs, np.asarray(best["optimum"]))
        for i, k in enumerate(knobs):
            grid = np.linspace(k.lo, k.hi, args.scan_points)
            sig, slope = optimise.scan(at_best, sample, k, grid)
            res.setdefault("scans", {})[k.name] = {
                "x": grid.tolist(),
                "sigma": sig.tolist(),
                "slope": slope.tolist(),
            }
            deg = k.path[-1] in ("gamma", "latitude", "longitude")
            fig = plotting.plot_design_scan(
                grid,
                sig,
                slope,
                k.name + (" [deg]" if deg else ""),
                best["optimum"][i],
                180 / math.pi if deg else 1.0,
            )
            stem = k.name.replace(":", "_")
            figures += plotting.save(fig, out / f"scan_{stem}")
            lines.append(f"![{k.name}](scan_{stem}.png)")
    if args.sigma_v_for is not None:
        root = optimise.sigma_v_for(design, sample, args.sigma_v_for)
        res["sigma_v_for"] = root
        span = f"{root['reachable'][0]:.3%} to {root['reachable'][1]:.3%}"
        lines += [
            "",
            f"sigma_v for sigma(H0)/H0 = {args.sigma_v_for:.3%}: {root['sigma_v']:.4g} "
            f"(sigma_v in [1e-4, 0.5] reaches {span}).",
        ]
    out.mkdir(parents=True, exist_ok=True)
    atomic_write(out / "design.json", lambda f: f.write(json.dumps(res, indent=1).encode()))
    atomic_write(out / "DESIGN.md", lambda f: f.write(("\n".join(lines) + "\n").encode()))
    say(f"design study -> {out / 'DESIGN.md'}")


def _design_studies(args, say, out: Path):
    import math

    from jaxsiren._io import atomic_write
    from jaxsiren.study import design_studies, plotting

    if out.exists() and not out.is_dir():
        raise NotADirectoryError(f"output directory {out} is a file")
    t0 = time.perf_counter()
    res = design_studies.run_studies(fast=args.fast, seed=args.seed or 0)
    res["wall_time_s"] = time.perf_counter() - t0
    out.mkdir(parents=True, exist_ok=True)
    for tag, name in design_studies.FIGURES.items():
        o = res[tag]["ce_aus_orientation"]
        fig = plotting.plot_design_scan(
            o["scan"]["gamma"],
            o["scan"]["sigma"],
            o["scan"]["slope"],
            "gamma of CE-AUS [deg]",
            o["gamma_only"]["best"]["optimum"][0],
            180 / math.pi,
        )
        plotting.save(fig, out / name)
    text = design_studies.render_studies(res)
    text += (
        f"\nRun: `jaxsiren design --preset{' --fast' if args.fast else ''}`, {res['wall_time_s']:.0f} s.\n"
    )
    atomic_write(out / "design_studies.json", lambda f: f.write(json.dumps(res, indent=1).encode()))
    atomic_write(out / "DESIGN_STUDIES.md", lambda f: f.write(text.encode()))
    say(f"design studies ({res['wall_time_s']:.0f} s) -> {out / 'DESIGN_STUDIES.md'}")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="jaxsiren", description=__doc__.split("\n\n")[0])
    p.add_argument("--quiet", action="store_true", help="no progress bars or summaries")
    p.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    p.add_argument(
        "--no-compile-cache",
        action="store_true",
        help="use neither the compilation cache nor stored programs ($JAXSIREN_CACHE_DIR, ~/.cache/jaxsiren)",
    )
    p.add_argument(
        "--distributed",
        action="store_true",
        help="run as one process of a jax.distributed job (see --coordinator, or a launcher JAX detects)",
    )
    p.add_argument("--coordinator", help="HOST:PORT of process 0 (default $JAX_COORDINATOR_ADDRESS)")
    p.add_argument("--num-processes", type=int, help="processes in the job (default $JAX_NUM_PROCESSES)")
    p.add_argument("--process-id", type=int, help="this process's rank (default $JAX_PROCESS_ID)")
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("reproduce", help="every result of the paper into one directory")
    r.add_argument("--out", default="jaxsiren-results")
    r.add_argument("--fast", action="store_true", help="smaller catalogs and chains (a smoke run)")
    r.add_argument("--seed", type=int, default=0)
    r.add_argument(
        "--resume", action="store_true", help="reuse the finished stages in --out (same settings and code)"
    )
    s = sub.add_parser("simulate", help="simulate one catalog")
    s.add_argument("target", help="a preset (A, B, C, D, ...) or a TOML configuration")
    s.add_argument(
        "--out", help="catalog file (.csv or .npz; default NAME.csv), or a folder for a streamed catalog"
    )
    s.add_argument("--events", "--n-events", type=int, dest="events", help="detected events to simulate")
    s.add_argument(
        "--part-size",
        type=int,
        help=f"stream into a folder (--out) in parts of this many events, resuming an interrupted run "
        f"(the default above {STREAM_ABOVE:,} events, or when --out has no .csv/.npz suffix)",
    )
    s.add_argument("--seed", type=int)
    s.add_argument("--waveform", help=WAVEFORM_HELP)
    s.add_argument("--json", action="store_true", help="print a JSON summary (with the Fisher sigma(H0)/H0)")
    f = sub.add_parser("fit", help="Lambda-CDM Fisher and NUTS from a catalog")
    f.add_argument("catalog")
    f.add_argument("--out")
    g = sub.add_parser("gp", help="GP reconstruction of H(z) from a catalog")
    g.add_argument("catalog")
    g.add_argument("--out", default=".")
    vf = sub.add_parser(
        "validate-fisher", help="check a catalog's Fisher errors against NUTS on the full likelihood"
    )
    vf.add_argument("catalog")
    vf.add_argument("--events", type=int, default=20, help="events at evenly spaced SNR ranks")
    vf.add_argument("--warmup", type=int, default=400)
    vf.add_argument("--samples", type=int, default=600, help="per chain (2 chains)")
    vf.add_argument("--seed", type=int, default=0)
    vf.add_argument("--out", help="write the table as JSON")
    pl = sub.add_parser("plot", help="the catalog figures")
    pl.add_argument("catalog")
    pl.add_argument("--out", default=".")
    d = sub.add_parser("design", help="optimise sigma(H0)/H0 over design knobs (gradient-based)")
    d.add_argument("target", nargs="?", help="a preset or a TOML configuration")
    d.add_argument("--preset", action="store_true", help="run the four worked design studies instead")
    d.add_argument("--fast", action="store_true", help="with --preset: 512 sources per sample, coarse grids")
    d.add_argument("--free", help="knobs, e.g. gamma:CE-AUS,lat:CE-AUS,lon:CE-AUS,noise:ET1,sigma_v")
    d.add_argument("--sigma-v-for", type=float, help="find the sigma_v giving this sigma(H0)/H0")
    d.add_argument(
        "--per-year",
        type=float,
        metavar="YEARS",
        help="fixed observing time instead of a fixed catalog: N from the rate, selection, duty cycles",
    )
    d.add_argument(
        "--counterpart-fraction",
        type=float,
        help="with --per-year and no jet/instrument: the fraction of detections that are bright sirens",
    )
    d.add_argument("--n-sources", type=int, default=4096)
    d.add_argument("--starts", type=int, default=3)
    d.add_argument("--box-deg", type=float, default=10.0, help="half-width of the lat/lon box [deg]")
    d.add_argument("--scan-points", type=int, default=9)
    d.add_argument("--seed", type=int)
    d.add_argument("--waveform", help=WAVEFORM_HELP)
    d.add_argument("--out", default="jaxsiren-design")
    ra = sub.add_parser("rates", help="joint GW + short-GRB detections per year and years to 1%% on H0")
    ra.add_argument("--network", default="ET+CE", help="a named network (ET, ET+CE, ...)")
    ra.add_argument(
        "--instrument", default="Fermi-GBM", help="Fermi-GBM, Swift-BAT, SVOM-ECLAIRs, THESEUS-XGIS"
    )
    ra.add_argument(
        "--jet",
        help="power-law-salafia2023 (default) or gaussian-gw170817; with --calibrate: default both",
    )
    ra.add_argument("--waveform", help=WAVEFORM_HELP)
    ra.add_argument("--snr-threshold", type=float, help="network SNR threshold (default: the network's)")
    ra.add_argument(
        "--local-rate", type=float, help="local BNS rate [Gpc^-3 yr^-1] (default: the jet's calibrated one)"
    )
    ra.add_argument(
        "--calibrate",
        action="store_true",
        help="fit the jet (--jet, or every family) and R0 to GRB 170817A and the GBM and BAT burst rates",
    )
    ra.add_argument(
        "--bns-fraction", type=float, default=0.8, help="with --calibrate: fraction of short GRBs from BNS"
    )
    ra.add_argument("--n-sources", type=int, default=16384)
    ra.add_argument("--seed", type=int, default=0)
    ra.add_argument(
        "--no-host", action="store_true", help="count every joint event as a siren (no host-redshift step)"
    )
    ra.add_argument(
        "--paper-budget",
        action="store_true",
        help="the paper's error budget (lensing alone) and detectors always on, instead of the full "
        "budget (500 km/s peculiar velocities) and 85%% duty cycles",
    )
    ra.add_argument("--json", action="store_true", help="print the results as JSON")
    for sp in (r, s, f, g, pl, d, ra):
        sp.add_argument("--quiet", action="store_true", default=argparse.SUPPRESS)
        sp.add_argument("--debug", action="store_true", default=argparse.SUPPRESS)
    return p


def cmd_calibrate(args, say):
    from jaxsiren.analysis.calibration import FAMILIES, calibrate

    names = [args.jet] if args.jet else sorted(FAMILIES)
    results = [calibrate(n, bns_fraction=args.bns_fraction) for n in names]
    if args.json:
        print(json.dumps([c.to_dict() for c in results], indent=1))
    else:
        for cal in results:
            for line in calibration_lines(cal):
                say(line)
    bad = [c for c in results if c.problems]
    if bad:
        raise ValueError("; ".join(f"calibration of {c.family!r} cannot meet its targets: " +
                                   ", ".join(c.problems) for c in bad))  # fmt: skip


def calibration_lines(cal) -> list[str]:
    """A calibration in words: parameters with errors, model against observed, checks."""
    out = [f"{cal.family}: R0 = {cal.local_rate:.4g} Gpc^-3/yr, chi2 = {cal.chi2:.2f} for {cal.dof} dof "
           f"(p = {cal.p_value:.2f})"]  # fmt: skip
    for name, value in cal.values.items():
        err = cal.errors[name]
        if name.startswith("ln_"):
            out.append(f"  {name[3:]:>14} = {math.exp(value):.4g} (x/÷ {math.exp(err):.3f})")
        else:
            out.append(f"  {name:>14} = {value:.4g} +- {err:.2g}")
    for r in cal.table:
        model = f"model {r['model']:.4g} (x/÷ {r['model_error_factor']:.2f})"
        out.append(f"  {r['name']:<28} observed {r['observed']:.4g}, target {r['target']:.4g}, "
                   f"{model}, pull {r['pull']:+.2f}")  # fmt: skip
    out += [f"  [{'ok' if ok else 'FAILED'}] {k}" for k, ok in cal.checks.items()]
    return out


def cmd_rates(args, say):
    from jaxsiren.study.assemble import joint_rates_of
    from jaxsiren.study.config import FULL_BUDGET, REALISTIC_DUTY_CYCLE, Configuration

    if args.calibrate:
        return cmd_calibrate(args, say)
    cfg = Configuration(
        "rates", network=args.network, snr_threshold=args.snr_threshold,
        jet=args.jet or "power-law-salafia2023",
        instrument=args.instrument, prior="implied", local_rate=args.local_rate, seed=args.seed,
        error_budget=None if args.paper_budget else dict(FULL_BUDGET),
        duty_cycle=None if args.paper_budget else REALISTIC_DUTY_CYCLE, waveform=args.waveform,
    )  # fmt: skip
    if args.n_sources < 100:
        raise ValueError(f"--n-sources must be >= 100, got {args.n_sources}")
    from jaxsiren.sirens.host import HostModel

    res = joint_rates_of(cfg, args.n_sources, host=None if args.no_host else HostModel()).to_dict()
    if args.json:
        print(json.dumps(res, indent=1))
        return
    r0 = res["local_rate_Gpc3_yr"]
    say(f"{res['network']} + {res['instrument']}, jet {res['jet']}, R0 = {r0:g} Gpc^-3/yr")
    say(f"  BNS mergers {res['bns_rate_per_yr']:.4g}/yr, GW-detected {res['gw_rate_per_yr']:.4g}/yr, "
        f"GRB in view {res['grb_rate_per_yr']:.4g}/yr")  # fmt: skip
    say(f"  joint GW+GRB {res['joint_rate_per_yr']:.4g}/yr; z quantiles {res['z_quantiles']}; "
        f"iota quantiles [deg] {res['iota_quantiles_deg']}")  # fmt: skip
    sirens = "joint events"
    if "host_rate_per_yr" in res:
        sirens = "with a host redshift"
        say(f"  with a host redshift {res['host_rate_per_yr']:.4g}/yr ({res['host_redshift_fraction']:.1%}; "
            f"spectroscopic {res['spectroscopic_fraction']:.1%}); GW Omega90 quantiles [deg^2] "
            f"{res['omega90_quantiles_deg2'] or 'not needed'}")  # fmt: skip
    say(f"  sigma(H0)/H0 = 1%: {res['events_to_1pct_H0']:.3g} events {sirens}, "
        f"{res['years_to_1pct_H0']:.3g} yr; 0.5%: {res['years_to_0.5pct_H0']:.3g} yr")  # fmt: skip


COMMANDS = {
    "rates": cmd_rates,
    "reproduce": cmd_reproduce,
    "simulate": cmd_simulate,
    "fit": cmd_fit,
    "gp": cmd_gp,
    "plot": cmd_plot,
    "validate-fisher": cmd_validate_fisher,
    "design": cmd_design,
}


def compile_cache_dir() -> Path:
    """The persistent compilation cache of the CLI: $JAXSIREN_CACHE_DIR, else
    $XDG_CACHE_HOME/jaxsiren/jax (default ~/.cache/jaxsiren/jax)."""
    import os

    if os.environ.get("JAXSIREN_CACHE_DIR"):
        return Path(os.environ["JAXSIREN_CACHE_DIR"])
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "jaxsiren" / "jax"


@contextlib.contextmanager
def compile_cache(path: Path | None = None):
    """JAX's persistent compilation cache, on while the block runs (an entry point's
    choice: the library itself never changes global JAX state). Every program is stored,
    however small: a run makes hundreds of 20-50 ms programs (eager array operations,
    blackjax and optimistix internals), and reading one back takes a few ms, which cut
    a warm `reproduce --fast` from 52 s to 43 s.

    On exit the options are restored and JAX's cache state is reset, so a Python caller of
    `main` (a notebook, a test) gets its process back as it was: its later programs are not
    written to the cache (computing a program's cache key and storing it cost time). JAX
    decides once per process whether the cache is on, at its first compile; the reset on
    entry makes it decide again, so the cache works in a process that compiled before.

    jaxsiren's own programs are also kept whole, traced and lowered, in ``PATH/programs``
    (`jaxsiren._program_store`): a warm run reads their executables back without tracing
    them again."""
    import jax
    from jax.experimental.compilation_cache import compilation_cache

    from jaxsiren._program_store import program_store

    path = compile_cache_dir() if path is None else Path(path)
    path.mkdir(parents=True, exist_ok=True)
    options = {
        "jax_compilation_cache_dir": str(path),
        "jax_persistent_cache_min_compile_time_secs": 0.0,
        "jax_persistent_cache_min_entry_size_bytes": 0,
    }
    before = {name: getattr(jax.config, name) for name in options}
    compilation_cache.reset_cache()
    for name, value in options.items():
        jax.config.update(name, value)
    try:
        with program_store(path / "programs"):
            yield path
    finally:
        for name, value in before.items():
            jax.config.update(name, value)
        compilation_cache.reset_cache()


def start_distributed(coordinator: str | None, num_processes: int | None, process_id: int | None) -> None:
    """`jax.distributed.initialize` for this process (an entry point's choice).

    Missing values come from $JAX_COORDINATOR_ADDRESS (read by JAX itself),
    $JAX_NUM_PROCESSES and $JAX_PROCESS_ID, else from the cluster JAX detects (Slurm,
    Open MPI, ...). On CPU the processes' collectives run over gloo.
    """
    import os

    import jax

    if num_processes is None and os.environ.get("JAX_NUM_PROCESSES"):
        num_processes = int(os.environ["JAX_NUM_PROCESSES"])
    if process_id is None and os.environ.get("JAX_PROCESS_ID"):
        process_id = int(os.environ["JAX_PROCESS_ID"])
    if num_processes is not None and num_processes < 1:
        raise ValueError(f"--num-processes must be >= 1, got {num_processes}")
    if process_id is not None and num_processes is not None and not 0 <= process_id < num_processes:
        raise ValueError(f"--process-id must be in [0, {num_processes - 1}], got {process_id}")
    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    jax.distributed.initialize(
        coordinator_address=coordinator, num_processes=num_processes, process_id=process_id
    )


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    import jax

    jax.config.update("jax_enable_x64", True)  # the CLI is an entry point: it needs float64
    if args.distributed:
        try:
            start_distributed(args.coordinator, args.num_processes, args.process_id)
        except (ValueError, RuntimeError) as exc:
            print(f"jaxsiren: error: --distributed: {exc}", file=sys.stderr)
            return 2
    if jax.process_index() != 0:
        args.quiet = True  # one process speaks

    def say(msg):
        if not args.quiet:
            print(msg)

    with contextlib.ExitStack() as scope:
        if not args.no_compile_cache:
            try:
                scope.enter_context(compile_cache())
            except OSError:  # an unwritable cache folder costs speed, not correctness
                pass
        try:
            out = getattr(args, "out", None)
            if args.command in ("gp", "plot") and out and Path(out).exists() and not Path(out).is_dir():
                raise NotADirectoryError(f"output directory {out} is a file")
            COMMANDS[args.command](args, say)
        except (ValueError, OSError, RuntimeError, KeyError) as exc:
            if args.debug:
                raise
            print(f"jaxsiren: error: {exc}", file=sys.stderr)
            return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
