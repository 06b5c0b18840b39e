"""`jaxsiren reproduce`: every result of the paper into one directory, with a report.

Writes the catalogs (CSV), every figure (PNG and PDF; the fast run PNG only),
``results.json`` (machine-readable, each number beside the paper's under ``paper``) and
``REPORT.md`` (the same numbers in tables with relative differences and Monte-Carlo
scatter, the figures embedded, versions, seed and wall time per stage). Files appear
complete or not at all.

The run is `STAGES`: a list of `Stage`s (a name, the stages whose outputs it needs, and a
function of the shared `Run`), so a study adds a stage rather than lines in one function;
each stage's units of work go through the `StageStore`, which is what resuming reuses.
"""

import dataclasses
import hashlib
import json
import math
import pickle
import platform
import time
import warnings
from collections.abc import Callable
from importlib import resources
from importlib.metadata import version
from pathlib import Path

import jax
import numpy as np

from jaxsiren._io import atomic_write, process_0_value, unreadable
from jaxsiren.analysis.inference import write_chains
from jaxsiren.sirens.catalog_io import write_catalog
from jaxsiren.sirens.counterpart import JET_LOCAL_RATES, JETS, jet
from jaxsiren.sirens.host import HostModel
from jaxsiren.study import assemble, pipeline, plotting, referee
from jaxsiren.study.config import FULL_BUDGET, REALISTIC_DUTY_CYCLE, preset

PAPER_CONFIGS = ("A", "B", "C", "D")
FURTHER = {
    "varied_mean": {k: f"{k}-measured" for k in PAPER_CONFIGS},
    "sfr": {"hopkins": "B-hopkins", "kistler": "B-kistler", "fiducial": "B"},
    "iota_prior": {"B": "B-jet", "D": "D-jet"},
}


class Settings:
    """Sizes of a run: the paper's (full) or a smoke run (fast); `overrides` replace any."""

    def __init__(self, fast: bool, **overrides):
        self.fast = fast
        self.n_events = 100 if fast else 1000
        self.scatter_seeds = 0 if fast else 4  # extra seeds for the catalog-to-catalog scatter
        self.nuts = {"n_warmup": 200, "n_samples": 300} if fast else {"n_warmup": 1000, "n_samples": 2000}
        self.n_resample = 20 if fast else 200
        self.n_angles = 16 if fast else 1024
        self.gp_starts = 1 if fast else 4
        self.rate_sources = 2048 if fast else 32768  # sources behind each joint-rate estimate
        self.rate_cases = RATE_CASES[-4:-2] if fast else RATE_CASES  # fast: ET+CE, power-law jet
        # The realistic rates (duty-cycled networks: 2^5 detector states on ET+CE, a program
        # per instrument, and GBM's 9x9 Fisher for its host step) and the jets' calibration
        # table (a sky-rate program per jet and instrument) compile more programs than the
        # smoke run's budget holds: the full run only (benchmarks/README.md has the cost).
        self.realistic_rate_cases = () if fast else REALISTIC_RATE_CASES
        self.calibration_table = not fast
        # 2^5 detector states make a duty-cycled source 32x the grid of an always-on one:
        # 4,096 sources (joint-rate scatter ~5%) keep the full run inside its 5 minutes.
        self.realistic_rate_sources = 4096
        # Each implied jet prior: as many as a rate case, whose prior the GRB-selected catalog
        # then reuses (`same_joint_rates`).
        self.implied_prior_sources = self.rate_sources
        # `referee`: the full budget on A-D's own events costs nothing; its new catalogs
        # (duty-cycled A-D twins, sky areas) compile per-detector and 9x9 Fisher programs,
        # ~25 s of a cold smoke run, so only the full run makes them.
        self.realistic_twins = not fast
        # The exact posterior beside each marginalised row: its programs for the 9x9-derived
        # blocks cost ~7 s of a cold smoke run; A-D's own exact table stays in both.
        self.exact_marginalised = not fast
        # The marginalised comparison needs 9x9 Fisher and Schur programs per network (~5 s of
        # a cold smoke run, which sits at its 60 s budget): the full run only.
        self.marginalised_configs = () if fast else PAPER_CONFIGS
        # A GRB-selected catalog draws ~11,000 sources per event (acceptance 9e-5 with GBM's
        # 64 ms threshold): 25 events in a smoke run, ~2.7e5 draws.
        self.jet_catalog_events = 25 if fast else self.n_events
        self.sky_events = 0 if fast else 500  # per network and duty cycle; 0: none
        self.sky_duty_cycles = (None, REALISTIC_DUTY_CYCLE)
        # The report embeds the PNGs; the PDFs (for a paper) cost 2 s of a smoke run.
        self.figure_formats = ("png",) if fast else ("png", "pdf")
        for k, v in overrides.items():
            if not hasattr(self, k):
                raise ValueError(f"unknown setting {k!r}")
            setattr(self, k, v)


def code_version() -> str:
    """jaxsiren's version and a hash of its source files: what made a stored stage."""
    h = hashlib.sha256()
    root = Path(str(resources.files("jaxsiren")))
    for f in sorted(root.rglob("*.py")):  # every module, in every subpackage
        h.update(f.relative_to(root).as_posix().encode() + f.read_bytes())
    return f"{version('jaxsiren')}+{h.hexdigest()[:16]}"


class StageStore:
    """Finished units of work of a run, kept in ``OUT/stages/UNIT.pkl``.

    Each file holds the unit's result with the fingerprint (settings, seed, code version)
    of the run that made it, and is written atomically, so an interrupted run leaves only
    complete files. With `resume`, a unit whose file exists, unpickles and carries this
    run's fingerprint is loaded instead of recomputed; anything else is redone.
    """

    def __init__(self, out: Path, fingerprint: dict, resume: bool):
        self.dir, self.fingerprint, self.resume = out / "stages", fingerprint, resume
        self.loaded: list[str] = []

    def __call__(self, unit: str, compute):
        path = self.dir / f"{unit}.pkl"
        stored = self._load(path) if self.resume else None
        # Under jax.distributed process 0 decides and the others read what it wrote.
        use = process_0_value(int(stored is not None))
        if use and stored is None:
            raise unreadable(path)
        if use:
            self.loaded.append(unit)
            return stored["value"]
        value = compute()
        record = {"fingerprint": self.fingerprint, "value": jax.tree.map(_to_host, value)}
        atomic_write(path, lambda f: pickle.dump(record, f, protocol=pickle.HIGHEST_PROTOCOL))
        return value

    def _load(self, path: Path) -> dict | None:
        """The stored record at `path` if it is readable and made by this run's fingerprint."""
        if not path.is_file():
            return None
        try:
            with open(path, "rb") as f:
                rec = pickle.load(f)
        except Exception:  # unreadable or from another version: redo it
            return None
        return rec if isinstance(rec, dict) and rec.get("fingerprint") == self.fingerprint else None


def _to_host(x):
    return np.asarray(x) if isinstance(x, jax.Array) else x


def _clean(x):
    """JSON-ready: numpy to Python, non-finite floats to None."""
    if isinstance(x, dict):
        return {str(k): _clean(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_clean(v) for v in x]
    if isinstance(x, np.ndarray):
        return _clean(x.tolist())
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    return x


def _write_text(path: Path, text: str) -> Path:
    return atomic_write(path, lambda f: f.write(text.encode()))


@dataclasses.dataclass
class Run:
    """What the stages of one `reproduce` run share: where it writes, its sizes and seed,
    its stage store, its progress callback, and what the finished stages made (`made`,
    by stage name)."""

    out: Path
    st: Settings
    seed: int
    store: StageStore
    report: Callable[[str, int, int], None]
    made: dict = dataclasses.field(default_factory=dict)
    figures: list = dataclasses.field(default_factory=list)

    def cfg_of(self, name: str, s: int | None = None):
        """The preset `name` at this run's sizes (seed `s`, default the run's)."""
        return preset(name).replace(
            n_events=self.st.n_events,
            seed=self.seed if s is None else s,
            implied_prior_sources=self.st.implied_prior_sources,
        )

    def fig(self, f, name: str) -> None:
        for p in plotting.save(f, self.out / "figures" / name, formats=self.st.figure_formats):
            if p.suffix == ".png":
                self.figures.append(str(p.relative_to(self.out)))


@dataclasses.dataclass(frozen=True)
class Stage:
    """One step of the paper: `run(Run)` reads the outputs of the stages it `needs` from
    ``Run.made`` and returns its own (kept under its name); its units of work go through
    the run's `StageStore`, so a resumed run reuses them."""

    name: str
    needs: tuple[str, ...]
    run: Callable[[Run], object]


def _catalogs(r: Run) -> dict:
    """Catalogs A-D and the variants of Sec. 5, written as CSV."""
    names = list(PAPER_CONFIGS) + sorted(
        {v for group in FURTHER.values() for v in group.values()} - set(PAPER_CONFIGS)
    )
    cats = {}
    for i, name in enumerate(names):
        r.report("catalogs", i, len(names))
        cats[name] = r.store(f"catalog_{name}", lambda name=name: pipeline.simulate(r.cfg_of(name)))
        write_catalog(cats[name], r.out / "catalogs" / f"{name}.csv")
    r.report("catalogs", len(names), len(names))
    return cats


def _scatter(r: Run) -> dict:
    """Catalog-to-catalog scatter: A-D with further seeds (statistics, Fisher, GP depth)."""
    extra = {k: [] for k in PAPER_CONFIGS}
    seeds = [r.seed + 1 + j for j in range(r.st.scatter_seeds)]
    total = len(seeds) * len(PAPER_CONFIGS)
    for j, s in enumerate(seeds):
        for i, k in enumerate(PAPER_CONFIGS):
            r.report("scatter", j * len(PAPER_CONFIGS) + i, total)
            extra[k].append(r.store(f"scatter_{k}_{s}", lambda k=k, s=s: _scatter_entry(r.cfg_of(k, s))))
    r.report("scatter", total, total)
    return extra


def _lcdm(r: Run) -> dict:
    """Lambda-CDM of A-D: Fisher, subsets, NUTS (chains written for arviz); warnings kept."""
    cats, lcdm, run_warnings = r.made["catalogs"], {}, []
    for i, k in enumerate(PAPER_CONFIGS):
        r.report("lcdm", i, 4)

        # A chain that does not converge is reported as such (Posterior.converged and the
        # report's table), not a reason to abandon the run: keep its warning as a record.
        def analyse(k=k):
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always", RuntimeWarning)
                res = pipeline.lcdm_analysis(cats[k], r.cfg_of(k), n_resample=r.st.n_resample, nuts=r.st.nuts)
            return res, [f"{k}: {w.message}" for w in caught]

        lcdm[k], caught = r.store(f"lcdm_{k}", analyse)
        run_warnings += caught
        (r.out / "chains").mkdir(parents=True, exist_ok=True)
        for label in ("mcmc", "mcmc_sigma0"):  # readable by arviz.from_dict (read_chains)
            write_chains(lcdm[k][label], r.out / "chains" / f"{k}_{label}.npz")
    r.report("lcdm", 4, 4)
    return {"by_config": lcdm, "warnings": run_warnings}


def _gp(r: Run) -> dict:
    """GP H(z) of A-D and the OHD reconstruction."""
    cats, gps = r.made["catalogs"], {}
    for i, k in enumerate(PAPER_CONFIGS):
        r.report("gp", i, 5)
        gps[k] = r.store(
            f"gp_{k}", lambda k=k: pipeline.gp_analysis(cats[k], r.cfg_of(k), n_starts=r.st.gp_starts)
        )
    ohd = r.store("ohd", pipeline.ohd_analysis)
    r.report("gp", 5, 5)
    return {"by_config": gps, "ohd": ohd}


def _further(r: Run) -> dict:
    """Further comparisons of Sec. 5: the Fisher of each variant catalog."""
    cats, further = r.made["catalogs"], {}
    for group, members in FURTHER.items():
        further[group] = {}
        for label, name in members.items():
            paper = pipeline.PAPER_FURTHER[name]
            further[group][label] = {
                **pipeline.fisher_summary(cats[name], r.cfg_of(name)),
                "mean_rel_error": float(np.mean(cats[name].sigma_inst / cats[name].dl)),
                "paper": {"sigma_H0_over_H0": paper[0], "sigma_Om": paper[1]},
            }
    return further


SFR_CURVES = (("Fiducial", "B"), ("Kistler", "B-kistler"), ("Hopkins", "B-hopkins"))
"""The SFR comparison's populations: (label, preset)."""


def _curves(r: Run) -> dict:
    """The model curves the figures draw: the sigma-v study of one interferometer (Fig.
    sigma_vs_v, 1,024 sky positions per point in the full run), each population's P(z),
    sigma_lens/d_L and the fiducial d_L(z). One stored unit, so the figures only draw and a
    run resumed in the figures computes nothing again."""

    def compute() -> dict:
        a, zl = r.cfg_of("A"), np.linspace(0, 5, 200)
        populations = ("A", *(name for _, name in SFR_CURVES))
        return {
            "sigma_vs_v": pipeline.sigma_vs_v_study(n_angles=r.st.n_angles, seed=r.seed),
            "p_of_z": {n: pipeline.theory_redshift_curve(r.cfg_of(n)) for n in populations},
            "lensing": (zl, pipeline.lensing_curve(zl)),
            "fiducial_dl": (zl, pipeline.fiducial_distance_curve(a, zl)),
        }

    return r.store("curves", compute)


def _figures(r: Run) -> None:
    """Every figure of the paper (`Run.figures` lists the PNGs), drawn from stored results."""
    cats, lcdm, curves = r.made["catalogs"], r.made["lcdm"]["by_config"], r.made["curves"]
    gps, ohd = r.made["gp"]["by_config"], r.made["gp"]["ohd"]
    a = r.cfg_of("A")
    r.fig(plotting.plot_sigma_vs_v(curves["sigma_vs_v"]), "sigma_vs_v")
    r.fig(
        plotting.plot_redshift_distributions(
            {"ET+CE": {"A": cats["A"], "B": cats["B"]}, "ET": {"C": cats["C"], "D": cats["D"]}},
            curves["p_of_z"]["A"],
        ),
        "z_distribution",
    )
    panels = {"ET+CE": ({"A": cats["A"], "B": cats["B"]}, 5.0), "ET": ({"C": cats["C"], "D": cats["D"]}, 3.5)}
    r.fig(plotting.plot_error_z(panels, curves["lensing"]), "error_z")
    fid = dict.fromkeys(PAPER_CONFIGS, curves["fiducial_dl"])  # one cosmology for all four
    mock = {k: (cats[k], 4.0 if k in "AB" else 3.0) for k in PAPER_CONFIGS}
    r.fig(plotting.plot_mock_data(mock, fid), "mock_data")
    r.fig(plotting.plot_lcdm_errors({k: lcdm[k]["subsets"] for k in PAPER_CONFIGS}, a.H0), "lcdm_error")
    posts = {
        k: {"simulation": lcdm[k]["mcmc"], r"$2d_L/\rho$": lcdm[k]["mcmc_sigma0"]} for k in PAPER_CONFIGS
    }
    r.fig(plotting.plot_posteriors(posts, (a.H0, a.Om)), "mcmc")
    r.fig(plotting.plot_gp_panels({k: (g["hubble"], g["model"]) for k, g in gps.items()}), "gp")
    r.fig(
        plotting.plot_gw_vs_ohd({k: g["hubble"] for k, g in gps.items()}, ohd["data"], ohd["hubble"]),
        "gw_vs_ohd",
    )
    sfr_cats = {label: cats[n] for label, n in SFR_CURVES}
    sfr_th = {label: curves["p_of_z"][n] for label, n in SFR_CURVES}
    r.fig(plotting.plot_sfr_comparison(sfr_cats, sfr_th), "sfr_comparison")
    varied = {k: (cats[f"{k}-measured"], cats[k]) for k in PAPER_CONFIGS}
    r.fig(plotting.plot_error_pairs(varied, labels=("varied v-bar", "fixed v-bar")), "error_varied_v")
    iota = {k: (cats[f"{k}-jet"], cats[k]) for k in ("B", "D")}
    r.fig(plotting.plot_error_pairs(iota, labels=("iota prior", "v prior")), "error_v_iota_BD")


def _counterparts(r: Run) -> dict:
    """Counterparts as physics (issue 11): nuisance parameters marginalised, joint rates, and
    a catalog whose events need a detected GRB, analysed with the jet's own prior."""
    cats, st = r.made["catalogs"], r.st
    counterparts = {"marginalised": {}, "rates": [], "jet_catalogs": {}}
    counterparts["calibration"] = (
        r.store("jet_calibration", _calibration_table) if st.calibration_table else []
    )
    for k in st.marginalised_configs:
        counterparts["marginalised"][k] = r.store(
            f"marginalised_{k}",
            lambda k=k: pipeline.marginalised_comparison(cats[k], r.cfg_of(k), exact=st.exact_marginalised),
        )
    joint = []  # (configuration, JointRates) of each rate case
    selections = {}  # network -> its sources and SNRs, shared by its jets and instruments

    def rates_of(cfg, net_name):
        if net_name not in selections:
            selections[net_name] = assemble.gw_selection_of(cfg, st.rate_sources)
        return assemble.joint_rates_of(cfg, st.rate_sources, selection=selections[net_name])

    for i, (net_name, jet_name, inst) in enumerate(st.rate_cases):
        r.report("counterparts", i, len(st.rate_cases))
        cfg = preset("B" if net_name == "ET+CE" else "D").replace(
            jet=jet_name, instrument=inst, prior="implied", seed=r.seed
        )
        rates = r.store(f"rates_{net_name}_{jet_name}_{inst}",
                        lambda cfg=cfg, net_name=net_name: rates_of(cfg, net_name))  # fmt: skip
        joint.append((cfg, rates))
        counterparts["rates"].append(rates.to_dict())
    counterparts["rates_realistic"] = []
    realistic = {}  # network -> duty-cycled sources and SNRs
    for net_name, jet_name, inst in st.realistic_rate_cases:
        cfg = preset("B" if net_name == "ET+CE" else "D").replace(
            jet=jet_name, instrument=inst, prior="implied", seed=r.seed, error_budget=dict(FULL_BUDGET),
            duty_cycle=REALISTIC_DUTY_CYCLE,
        )  # fmt: skip
        if net_name not in realistic:
            realistic[net_name] = assemble.gw_selection_of(cfg, st.realistic_rate_sources)
        rates = r.store(
            f"rates_realistic_{net_name}_{jet_name}_{inst}",
            lambda cfg=cfg, net_name=net_name: assemble.joint_rates_of(
                cfg, st.realistic_rate_sources, selection=realistic[net_name], host=HostModel()
            ),
        )
        counterparts["rates_realistic"].append(rates.to_dict())
    for name in JET_CATALOGS:
        cj = r.cfg_of(name).replace(n_events=st.jet_catalog_events)
        # Its implied prior is a rate case's own when the sizes agree: not estimated twice.
        shared = [rt for c, rt in joint if assemble.same_joint_rates(c, cj)]
        implied = shared[0] if shared and st.rate_sources == cj.implied_prior_sources else None
        cat = r.store(f"catalog_{name}", lambda cj=cj, rates=implied: pipeline.simulate(cj, implied=rates))
        write_catalog(cat, r.out / "catalogs" / f"{name}.csv")
        counterparts["jet_catalogs"][name] = {
            **pipeline.fisher_summary(cat, cj),
            "acceptance_rate": cat.acceptance_rate,
            "median_z": float(np.median(cat.z)),
            "mean_sigma_dl_over_dl": float(np.mean(cat.sigma_inst / cat.dl)),
            "compare_to": name.split("-")[0],
            "n_events": len(cat),
            "compare_n_events": len(cats[name.split("-")[0]]),
        }
    r.report("counterparts", len(st.rate_cases), len(st.rate_cases))
    return counterparts


def _referee(r: Run) -> dict:
    """Beyond the paper (`referee`): the full error budget, duty cycles and sky areas."""
    st = r.st
    return referee.run_stage(
        r.made["catalogs"],
        r.cfg_of,
        r.store,
        r.report,
        seed=r.seed,
        realistic=st.realistic_twins,
        n_sky=st.sky_events,
        duty_cycles=st.sky_duty_cycles,
    )


STAGES = (
    Stage("catalogs", (), _catalogs),
    Stage("scatter", (), _scatter),
    Stage("lcdm", ("catalogs",), _lcdm),
    Stage("gp", ("catalogs",), _gp),
    Stage("further", ("catalogs",), _further),
    Stage("curves", (), _curves),
    Stage("figures", ("catalogs", "lcdm", "gp", "curves"), _figures),
    Stage("counterparts", ("catalogs",), _counterparts),
    Stage("referee", ("catalogs",), _referee),
)
"""The paper end to end, in order; each stage's wall time is reported under its name."""


def reproduce(
    out: str | Path = "jaxsiren-results",
    *,
    fast: bool = False,
    seed: int = 0,
    progress=None,
    resume: bool = False,
    settings: dict | None = None,
) -> dict:
    """Run the whole paper (`STAGES`) into `out`; returns the results dictionary (also
    results.json).

    `progress(stage, i, n)` is called as work proceeds (the CLI draws bars with it).
    Every catalog, scatter seed, Lambda-CDM analysis and GP is kept in ``out/stages``
    (`StageStore`); with `resume`, those made by the same settings and code are reused, so
    an interrupted run continues where it stopped and ends with the same results.json.
    `settings` overrides the run sizes of `Settings` (e.g. for tests).
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise NotADirectoryError(f"output directory {out} is a file")
    out.mkdir(parents=True, exist_ok=True)
    (out / "catalogs").mkdir(exist_ok=True)
    (out / "figures").mkdir(exist_ok=True)
    st = Settings(fast, **(settings or {}))
    store = StageStore(out, {"settings": _clean(vars(st)), "seed": seed, "code": code_version()}, resume)
    run = Run(out, st, seed, store, progress or (lambda stage, i, n: None))
    wall: dict[str, float] = {}
    for stage in STAGES:
        missing = [n for n in stage.needs if n not in run.made]
        if missing:
            raise RuntimeError(f"stage {stage.name!r} needs {missing}, which come later in STAGES")
        t0 = time.perf_counter()
        run.made[stage.name] = stage.run(run)
        wall[stage.name] = round(time.perf_counter() - t0, 2)
    made = run.made
    results = _collect(
        made["catalogs"], made["scatter"], made["lcdm"]["by_config"], made["gp"]["by_config"],
        made["further"], run.figures, st, seed, wall,
    )  # fmt: skip
    results["counterparts"] = made["counterparts"]
    results["referee"] = made["referee"]
    results["warnings"] = made["lcdm"]["warnings"]
    results["resumed_units"] = store.loaded
    _write_text(out / "results.json", json.dumps(_clean(results), indent=1))
    _write_text(out / "REPORT.md", render_report(results))
    return results


def _posterior_summary(post):
    if not post.converged:
        return None  # R-hat > 1.01: not reported (the flag says why)
    return {n: [float(post.mean[i]), float(post.std[i])] for i, n in enumerate(post.names)}


def _scatter_entry(c) -> dict:
    cat = pipeline.simulate(c)
    return {
        "acceptance_rate": cat.acceptance_rate,
        **dict(zip(("snr_mean", "snr_std"), cat.snr_stats(), strict=True)),
        **pipeline.fisher_summary(cat, c),
        "gp_z_10pct": pipeline.gp_analysis(cat, c, n_starts=1)["gp_z_10pct"],
    }


def _calibration_table() -> list:
    """Each jet preset with the R0 it ships with, and as its sources published it (R0 = 300),
    against the observed sky (`jaxsiren.analysis.calibration.assess`: no fit)."""
    from jaxsiren.analysis.calibration import FAMILIES, assess

    out = []
    for name in sorted(JETS):
        for label, (j, r0) in (("calibrated", (jet(name), JET_LOCAL_RATES[name])),
                               ("as published, R0 = 300", FAMILIES[name].published())):  # fmt: skip
            table, checks = assess(j, r0)
            out.append({"jet": name, "parameters": label, "local_rate_Gpc3_yr": float(r0),
                        "rows": table, "checks": checks})  # fmt: skip
    return out


REALISTIC_RATE_CASES = tuple(
    [
        (n, "power-law-salafia2023", i)
        for n in ("ET", "ET+CE")
        for i in ("Fermi-GBM", "Swift-BAT", "THESEUS-XGIS")
    ]
    + [("ET+CE", "gaussian-gw170817", "Fermi-GBM")]
)
"""(network, jet, instrument) of the report's realistic joint-rate table: calibrated jets,
the full budget, 85% duty cycles and the host step."""

RATE_CASES = tuple(
    (n, j, i)
    for n in ("ET", "ET+CE")
    for j in ("power-law-salafia2023", "gaussian-gw170817")
    for i in ("Fermi-GBM", "THESEUS-XGIS")
)
"""(network, jet, instrument) of the report's joint-rate table."""
JET_CATALOGS = ("B-jet-gbm",)


def _collect(cats, extra, lcdm, gps, further, figures, st, seed, wall):
    out = {}
    for k in PAPER_CONFIGS:
        cat, lc, g = cats[k], lcdm[k], gps[k]
        mean, std = cat.snr_stats()
        entry = {
            "acceptance_rate": cat.acceptance_rate,
            "snr_mean": mean,
            "snr_std": std,
            "sigma_H0_over_H0": lc["sigma_H0_over_H0"],
            "sigma_Om": lc["sigma_Om"],
            "n_events_for_1pct_H0": lc["n_events_for_1pct_H0"],
            "n_events_for_1pct_H0_scatter": lc["n_events_for_1pct_H0_scatter"],
            "mcmc": _posterior_summary(lc["mcmc"]),
            "mcmc_sigma0": _posterior_summary(lc["mcmc_sigma0"]),
            "mcmc_diagnostics": {
                label: {
                    "rhat": lc[label].rhat,
                    "ess": lc[label].ess,
                    "divergences": lc[label].divergences,
                    "converged": lc[label].converged,
                }
                for label in ("mcmc", "mcmc_sigma0")
            },  # fmt: skip
            "fisher_sigma0": lc["fisher_sigma0"],
            "gp_z_10pct": g["gp_z_10pct"],
            "gp_z_departure": g["gp_z_departure"],
            "gp_hyperparameters": {"sigma_f_Mpc": g["fit"].amplitude, "length_scale": g["fit"].length_scale},
            "paper": {**pipeline.PAPER[k], **pipeline.PAPER_LCDM[k], **pipeline.PAPER_GP[k]},
        }
        rows = [
            {
                q: r[q]
                for q in (
                    "acceptance_rate",
                    "snr_mean",
                    "snr_std",
                    "sigma_H0_over_H0",
                    "sigma_Om",
                    "gp_z_10pct",
                )
            }
            for r in extra[k]
        ]
        rows.append({q: entry[q] for q in rows[0]} if rows else {})
        entry["scatter"] = {
            q: float(np.nanstd([r[q] for r in rows], ddof=1)) if len(rows) > 1 else None
            for q in (rows[0] if rows else {})
        }
        entry["scatter_seeds"] = len(rows)
        entry["scatter_samples"] = rows
        out[k] = entry
    return {
        "catalogs": out,
        "further": further,
        "figures": figures,
        "catalog_files": [f"catalogs/{k}.csv" for k in cats],
        "settings": {"fast": st.fast, "n_events": st.n_events, "seed": seed, "nuts": st.nuts},
        "versions": {
            "jaxsiren": version("jaxsiren"),
            "jax": jax.__version__,
            "numpy": np.__version__,
            "python": platform.python_version(),
            "machine": platform.machine(),
        },
        "wall_time_s": wall,
    }


BELGACEM_2019 = (
    "Belgacem et al. 2019 (JCAP 08, 015; arXiv:1907.01487): ET + 2 CE with a THESEUS-like "
    "monitor, 907 joint detections in 10 years (~91/yr), as the paper quotes"
)


def _calibration_lines(rows: list) -> list[str]:
    """The jets against the observed sky (`_calibration_table`)."""
    lines = ["", "## Jets calibrated on the observed short-GRB sky", "",
             "The full run; `--fast` leaves it out.", "",
             "Each jet preset with the R0 it ships with (fitted by `jaxsiren rates --calibrate` to GRB "
             "170817A and 80% of the observed GBM and BAT short-GRB rates; the 80% BNS fraction is our "
             "assumption), and with its sources' own parameters at R0 = 300 (not calibrated). Rates are "
             "BNS-origin bursts per year in each instrument's field of view and duty cycle.", "",
             "| jet | parameters | R0 | L_iso(20 deg) [erg/s] | E_p(20 deg) [keV] | GBM /yr | BAT /yr | "
             "GBM/BAT | checks failed |", "|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    obs = {x["name"]: x["observed"] for x in rows[0]["rows"]} if rows else {}
    keys = ("L_iso(GRB 170817A) [erg/s]", "E_p(GRB 170817A) [keV]", "Fermi-GBM short GRBs [1/yr]",
            "Swift-BAT short GRBs [1/yr]")  # fmt: skip
    lum, ep, gbm, bat = (obs.get(k) for k in keys)
    if rows:
        lines.append(f"| observed (all progenitors) | Goldstein et al. 2017; von Kienlin et al. 2020; "
                     f"Sakamoto et al. 2011 | - | {lum:.3g} | {ep:.3g} | {gbm:.3g} | {bat:.3g} | "
                     f"{gbm / bat:.2f} | - |")  # fmt: skip
    for e in rows:
        m = {x["name"]: x["model"] for x in e["rows"]}
        failed = [k for k, ok in e["checks"].items() if not ok]
        g, b = m["Fermi-GBM short GRBs [1/yr]"], m["Swift-BAT short GRBs [1/yr]"]
        lines.append(f"| {e['jet']} | {e['parameters']} | {e['local_rate_Gpc3_yr']:.4g} | "
                     f"{m['L_iso(GRB 170817A) [erg/s]']:.3g} | {m['E_p(GRB 170817A) [keV]']:.3g} | {g:.3g} | "
                     f"{b:.3g} | {g / b:.2f} | {'; '.join(failed) or 'none'} |")  # fmt: skip
    return lines


def _realistic_rate_lines(rows: list) -> list[str]:
    """Joint rates with the calibrated jets, the full budget, duty cycles and the host step."""
    lines = ["", "## Joint GW + short-GRB sirens per year (calibrated jets, full budget, duty cycles, hosts)",
             "", "The full run; `--fast` leaves this section out.", "",
             "Calibrated jets at their R0; every detector on 85% of the time, independently; the full "
             "error budget (500 km/s peculiar velocities); only joint events with a host redshift count "
             "as sirens, each with its kind's redshift error (`jaxsiren.analysis.host_step`). GW Omega90 "
             "is computed where the instrument's own localisation leaves the optical search in doubt "
             f"(GBM). Published forecast to set beside the ET+CE rows: {BELGACEM_2019}.", "",
             "| network | jet | instrument | joint /yr | with host z /yr | host fraction | spectroscopic | "
             "GW Omega90 50/90% [deg^2] | sirens for 1% | years to 1% | years to 0.5% |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for e in rows:
        om = e.get("omega90_quantiles_deg2") or {}
        area = "/".join(_fmt(om[q], 3) for q in ("0.5", "0.9")) if om else "not needed"
        lines.append(f"| {e['network']} | {e['jet']} | {e['instrument']} | {e['joint_rate_per_yr']:.3g} | "
                     f"{e['host_rate_per_yr']:.3g} | {e['host_redshift_fraction']:.1%} | "
                     f"{e['spectroscopic_fraction']:.1%} | {area} | {_fmt(e['events_to_1pct_H0'], 3)} | "
                     f"{_fmt(e['years_to_1pct_H0'], 3)} | {_fmt(e['years_to_0.5pct_H0'], 3)} |")  # fmt: skip
    if not rows:
        lines.append("| (the full run) |" + " |" * 10)
    return lines


def _iota_by_z_lines(rows: list) -> list[str]:
    """Mean inclination of joint events by redshift, and sigma(H0) per event with the pooled
    and the redshift-conditioned prior (the first rate case)."""
    if not rows:
        return []
    e = rows[0]
    edges = [*e["z_edges"], None]
    cells = [
        f"{lo:g}-{hi:g}" if hi is not None else f">{lo:g}"
        for lo, hi in zip(edges[:-1], edges[1:], strict=True)
    ]
    keep = [i for i, f in enumerate(e["joint_fraction_by_z"]) if f >= 0.005]
    share = " | ".join(f"{e['joint_fraction_by_z'][i]:.1%}" for i in keep)
    iota = " | ".join(f"{e['mean_iota_deg_by_z'][i]:.1f}" for i in keep)
    case = f"{e['network']}, {e['jet']}, {e['instrument']}"
    return ["", f"Inclination of the joint events by redshift ({case}; bins holding >= 0.5% of them). "
            "One prior pooled over redshift is too narrow for the nearby events and too wide for the "
            "distant ones; each event is analysed with its redshift's prior (`RedshiftBinnedPrior`): "
            f"sigma(H0)/H0 per joint event {_pct(e['sigma_H0_over_H0_one_event'])} with it, "
            f"{_pct(e['sigma_H0_over_H0_one_event_pooled_prior'])} with the pooled prior (which also biases "
            "H0: -0.19% on 8,192 noise-free GRB-selected events against -0.005%, "
            "`tests/test_conditioned_prior.py`).", "",
            "| z | " + " | ".join(cells[i] for i in keep) + " |", "|---|" + "---|" * len(keep),
            f"| share of joint events | {share} |", f"| mean iota [deg] | {iota} |", ""]  # fmt: skip


def _fmt(x, digits=4):
    return "-" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.{digits}g}"


def _pct(x, digits=3):
    """A fraction as a percentage; "-" where it is missing or infinite (no measurement)."""
    return "-" if x is None or not math.isfinite(x) else f"{x:.{digits}%}"


def _rel(ours, paper):
    if ours is None or paper is None or not math.isfinite(ours) or paper == 0:
        return "-"
    return f"{(ours - paper) / paper:+.1%}"


REPORTED = (
    "acceptance_rate",
    "snr_mean",
    "snr_std",
    "sigma_H0_over_H0",
    "sigma_Om",
    "n_events_for_1pct_H0",
    "gp_z_10pct",
    "gp_z_departure",
)


def render_report(res: dict) -> str:
    """REPORT.md text: every number of the paper beside ours."""
    r = res["catalogs"]
    lines = ["# jaxsiren reproduction of Du & Xu (short-GRB priors on BNS standard sirens)", ""]
    s = res["settings"]
    lines += [
        f"Run: {'FAST smoke run' if s['fast'] else 'full'}; {s['n_events']} events per catalog; "
        f"seed {s['seed']}; NUTS 4 chains x ({s['nuts']['n_warmup']} warmup + "
        f"{s['nuts']['n_samples']} samples).",
        (
            f"Seed scatter: standard deviation over {r['A']['scatter_seeds']} catalogs with different seeds."
            if r["A"]["scatter_seeds"] > 1
            else "No seed scatter in this run (fast mode); the full run repeats A-D with 4 more seeds."
        ),
        "",
        "## Catalogs, Lambda-CDM Fisher and GP depth",
        "",
        "| config | quantity | ours | seed scatter | paper | ours vs paper |",
        "|---|---|---|---|---|---|",
    ]
    for k, e in r.items():
        for q in REPORTED:
            sc = e["scatter"].get(q) if q != "n_events_for_1pct_H0" else e["n_events_for_1pct_H0_scatter"]
            lines.append(f"| {k} | {q} | {_fmt(e[q])} | {_fmt(sc, 2)} | {_fmt(e['paper'].get(q))} | "
                         f"{_rel(e[q], e['paper'].get(q))} |")  # fmt: skip
    lines += ["", "## MCMC (NUTS), mean ± 1σ", ""]
    lines += ["| config | case | H0 ours | H0 paper | Om ours | Om paper |", "|---|---|---|---|---|---|"]
    for k, e in r.items():
        for label in ("mcmc", "mcmc_sigma0"):
            ours, paper = e[label], e["paper"][label]
            case = "simulation" if label == "mcmc" else "2 d_L/rho"
            if ours is None:
                lines.append(
                    f"| {k} | {case} | not converged (R-hat > 1.01) | {paper['H0']} | - | {paper['Om']} |"
                )
                continue
            h0 = f"{ours['H0'][0]:.2f} ± {ours['H0'][1]:.2f} | {paper['H0'][0]} ± {paper['H0'][1]}"
            om = f"{ours['Om'][0]:.4f} ± {ours['Om'][1]:.4f} | {paper['Om'][0]} ± {paper['Om'][1]}"
            lines.append(f"| {k} | {case} | {h0} | {om} |")
    lines += ["", "## Further comparisons (paper Sec. 5): Fisher errors with all events", "",
              "| comparison | case | sigma(H0)/H0 ours | paper | sigma(Om) ours | paper | mean sigma_dL/dL |",
              "|---|---|---|---|---|---|---|"]  # fmt: skip
    for group, members in res["further"].items():
        for label, e in members.items():
            lines.append(
                f"| {group} | {label} | {e['sigma_H0_over_H0']:.4%} | {e['paper']['sigma_H0_over_H0']:.3%} | "
                f"{e['sigma_Om']:.4f} | {e['paper']['sigma_Om']} | {e['mean_rel_error']:.4f} |"
            )
    lines += _render_counterparts(res.get("counterparts"), r)
    lines += referee.render(res.get("referee"))
    lines += ["", "## Figures", ""]
    lines += [f"![{Path(f).stem}]({f})" for f in res["figures"]]
    lines += ["", "## Catalogs", ""] + [f"- [{f}]({f})" for f in res["catalog_files"]]
    lines += ["", "## Run", "", f"versions: {res['versions']}", "", "wall time per stage [s]: " + ", ".join(
        f"{k} {v}" for k, v in res["wall_time_s"].items())]  # fmt: skip
    return "\n".join(lines) + "\n"


def _render_counterparts(c: dict | None, r: dict) -> list[str]:
    """REPORT.md lines of the counterpart section (nothing for results without one)."""
    if not c:
        return []
    lines = ["", "## Nuisance parameters marginalised (same events, same prior)", "",
             "sigma(H0)/H0 with H0 and Om free. paper: every parameter but (d_L, v) known; "
             "sky known: psi, phi_c, t_c, M_c, eta marginalised; sky free: all seven. Ill-conditioned: "
             "events where a degeneracy among the nuisance parameters reaches (d_L, v) beyond "
             "round-off (`MarginalFisher.ill_conditioned`).", "",
             "Exact: the same blocks through the exact (d_L, v) posterior (`distance_error(..., "
             "method=\"exact\")`, a comoving-volume d_L prior), events at sigma_dL/d_L >= "
             f"{pipeline.UNINFORMATIVE:g} left out of sigma(H0) and counted (the full run; "
             "`--fast` leaves them out).", "",
             "| config | Fisher | sigma(H0)/H0 | sigma(Om) | mean sigma_dL/dL | median sigma_dL/dL by z bin "
             f"{list(zip(pipeline.Z_BINS[:-1], pipeline.Z_BINS[1:], strict=True))} | ill-conditioned "
             "| exact: sigma(H0)/H0 | exact: mean sigma_dL/dL | exact: left out |",
             "|---|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    if not c["marginalised"]:
        lines += ["| (the full run; `--fast` leaves this section out) |" + " |" * 9]
    for k, rows in c["marginalised"].items():
        for label, e in rows.items():
            by_z = ", ".join(_fmt(x, 3) for x in e["sigma_dl_over_dl_by_z"])
            x = e.get("exact")
            exact = (f"{_pct(x['sigma_H0_over_H0_exact'])} | {x['mean_sigma_dl_over_dl_exact']:.4f} | "
                     f"{x['n_uninformative']}") if x else "- | - | -"  # fmt: skip
            lines.append(f"| {k} | {label} | {_pct(e['sigma_H0_over_H0'])} | {e['sigma_Om']:.4f} | "
                         f"{e['mean_sigma_dl_over_dl']:.4f} | {by_z} | {e['ill_conditioned']} | "
                         f"{exact} |")  # fmt: skip
    lines += _calibration_lines(c.get("calibration", []))
    lines += _realistic_rate_lines(c.get("rates_realistic", []))
    lines += ["", "## Joint GW + short-GRB rates under the paper's assumptions", "",
              "The calibrated jets and their R0 (Gpc^-3 yr^-1), but the paper's budget (lensing alone), "
              "detectors always on and every joint event counted as a siren (no host step): the "
              "numbers to set beside the table above. Years for sigma(H0)/H0 = 1% (0.5%), analysed "
              "with the inclination prior the jet implies.", "",
              "| network | jet | instrument | R0 | GW /yr | GRB in view /yr | joint /yr | z 10/50/90% | "
              "iota 50/90% [deg] | events for 1% | years to 1% | years to 0.5% |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    lines += _iota_by_z_lines(c["rates"])
    for e in c["rates"]:
        zq = "/".join(f"{x:.2f}" for x in e["z_quantiles"].values())
        iq = "/".join(f"{e['iota_quantiles_deg'][q]:.1f}" for q in ("0.5", "0.9"))
        lines.append(
            f"| {e['network']} | {e['jet']} | {e['instrument']} | {e['local_rate_Gpc3_yr']:g} | "
            f"{e['gw_rate_per_yr']:.3g} | {e['grb_rate_per_yr']:.3g} | {e['joint_rate_per_yr']:.3g} | {zq} | "
            f"{iq} | {_fmt(e['events_to_1pct_H0'], 3)} | {_fmt(e['years_to_1pct_H0'], 3)} | "
            f"{_fmt(e['years_to_0.5pct_H0'], 3)} |"
        )
    lines += ["", "## Catalogs whose events need a detected GRB", "",
              "At the paper-assumption catalog's size: sigma(H0)/H0 x sqrt(events / its events) "
              "(sigma ~ 1/sqrt(N) at fixed per-event errors).", "",
              "| catalog | events | acceptance | median z | mean sigma_dL/dL | sigma(H0)/H0 | sigma(Om) | "
              "paper-assumption catalog | its sigma(H0)/H0 | ours at its size |",
              "|---|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for name, e in c["jet_catalogs"].items():
        ref = e["compare_to"]
        ref_s = r[ref]["sigma_H0_over_H0"] if ref in r else None
        n, n_ref = e.get("n_events"), e.get("compare_n_events")
        scaled = e["sigma_H0_over_H0"] * math.sqrt(n / n_ref) if n and n_ref else None
        lines.append(
            f"| {name} | {n if n else '-'} | {e['acceptance_rate']:.2e} | {e['median_z']:.2f} | "
            f"{e['mean_sigma_dl_over_dl']:.4f} | {e['sigma_H0_over_H0']:.3%} | {e['sigma_Om']:.4f} | {ref} | "
            f"{_pct(ref_s)} | {_pct(scaled)} |"
        )
    return lines
