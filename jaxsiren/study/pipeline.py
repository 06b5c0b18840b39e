"""The paper end to end: each study as a function from a configuration to a result.

This is the only module that reaches across the whole stack.
"""

from importlib.metadata import version

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from jaxsiren.analysis.gp import (
    departure_redshift,
    depth_of_precision,
    fit_gp,
    hubble_direct,
    hubble_from_distances,
    load_ohd,
    reconstruct,
)
from jaxsiren.analysis.inference import (
    catalog_data,
    events_for_precision,
    fisher_sigmas,
    sample_posterior,
    subset_errors,
)
from jaxsiren.cosmology import FlatLambdaCDM, hubble_parameter, luminosity_distance
from jaxsiren.gw.detectors import et_triangle
from jaxsiren.gw.fisher import PAPER_PARAMETERS, fisher_matrix, marginal_fisher, waveform_parameters
from jaxsiren.gw.localisation import area_fraction_below
from jaxsiren.gw.network import network
from jaxsiren.gw.waveform import SourceParams
from jaxsiren.sirens.catalog import Catalog, simulate_catalog
from jaxsiren.sirens.distance_errors import FISHER_TOLERANCE, UNINFORMATIVE, distance_error, fisher_validity
from jaxsiren.sirens.error_budget import lensing_error, total_error
from jaxsiren.sirens.exact_posterior import DistancePrior
from jaxsiren.sirens.population import redshift_table
from jaxsiren.sirens.priors import FaceOnPrior, FlatPrior
from jaxsiren.sirens.stream import DEFAULT_PART_SIZE, StreamedCatalog, stream_catalog
from jaxsiren.study.assemble import (
    cosmology_of,
    counterpart_of,
    error_budget_of,
    joint_rates_of,
    network_of,
    population_of,
    priors_of,
)
from jaxsiren.study.config import Configuration

# GW170817-like masses of the paper's Fig. sigma_vs_v: source-frame chirp mass 1.188 Msun,
# m2/m1 = 0.85 (so eta = q/(1+q)^2).
GW170817_MC = 1.188
GW170817_Q = 0.85


class SigmaVsV(eqx.Module):
    """Result of `sigma_vs_v_study` (host arrays)."""

    v: np.ndarray
    z: np.ndarray
    sigma_v: np.ndarray
    rel_error: np.ndarray
    """Mean over (theta, phi, psi) of sigma_dL/d_L, shape (n_z, n_sigma_v, n_v)."""
    detector: str = eqx.field(static=True)


def sigma_vs_v_study(
    z=(0.5, 1.0, 2.0, 5.0),
    sigma_v=(0.05, 0.003),
    v=None,
    n_angles: int = 1024,
    seed: int = 0,
    method: str = "gaussian",
    cosmo=None,
) -> SigmaVsV:
    """Paper Fig. sigma_vs_v: d_L error against v for one stationary ET-D interferometer.

    GW170817-like masses at each z, the (d_L, v) Fisher matrix from jacfwd with the
    Earth held still, the face-on prior of each sigma_v, averaged over `n_angles`
    isotropic sky positions and polarizations. `method` is passed to `distance_error`
    ("gaussian": Fisher plus prior, the paper's regime for this figure).
    """
    cosmo = cosmo if cosmo is not None else FlatLambdaCDM(H0=67.8, Om=0.308)
    # The events are host (numpy) arrays: the batched entry points take them as they are,
    # so the study compiles the Fisher and error programs and no array operation of its own.
    v = np.asarray(jnp.linspace(0.75, 1.0, 26) if v is None else v, dtype=float)
    z = np.asarray(z, dtype=float)
    key_t, key_p, key_s = jax.random.split(jax.random.key(seed), 3)
    theta = np.asarray(jnp.arccos(jax.random.uniform(key_t, (n_angles,), minval=-1.0, maxval=1.0)))
    phi = np.asarray(jax.random.uniform(key_p, (n_angles,), maxval=2 * np.pi))
    psi = np.asarray(jax.random.uniform(key_s, (n_angles,), maxval=np.pi))
    eta = GW170817_Q / (1 + GW170817_Q) ** 2
    det = et_triangle()[0]
    net = network((det,))
    shape = (v.size, n_angles)
    out = np.zeros((z.size, len(sigma_v), v.size))
    for i, zi in enumerate(z):
        ev = SourceParams(
            mc=np.full(shape, GW170817_MC * (1 + zi)),
            eta=np.full(shape, eta),
            dl=np.full(shape, luminosity_distance(cosmo, zi)),
            theta=np.broadcast_to(theta, shape),
            phi=np.broadcast_to(phi, shape),
            psi=np.broadcast_to(psi, shape),
            v=np.broadcast_to(v[:, None], shape),
        )
        fim = fisher_matrix(ev, net, earth_rotation=False)
        for j, s in enumerate(sigma_v):
            err = distance_error(fim, ev.dl, ev.v, FaceOnPrior(s), method=method)
            out[i, j] = np.mean(np.asarray(err.sigma) / ev.dl, axis=-1)
    return SigmaVsV(v=v, z=z, sigma_v=np.asarray(sigma_v, dtype=float), rel_error=out, detector=det.name)


# --- Catalogs from configurations (paper Secs. 2.4 and 3.1-3.2) ---------------------------

# The paper's numbers (Du & Xu), for the comparison tables.
PAPER = {
    "A": {"acceptance_rate": 0.789, "snr_mean": 22.45, "snr_std": 13.68},
    "B": {"acceptance_rate": 0.824, "snr_mean": 22.68, "snr_std": 14.16},
    "C": {"acceptance_rate": 0.357, "snr_mean": 13.08, "snr_std": 8.53},
    "D": {"acceptance_rate": 0.435, "snr_mean": 13.48, "snr_std": 8.60},
}


def _simulation_arguments(cfg: Configuration, batch_size: int | None, implied=None) -> dict:
    """`simulate_catalog`'s keyword arguments for a configuration (all but key and size).

    With a jet and an instrument, sources are drawn isotropically and kept if GW and GRB
    are both detected; prior "implied" analyses each with the inclination prior the jet
    implies for such events at its redshift (`JointRates.prior_by_z` of `joint_rates_of`,
    or of `implied` if the caller has them), any other prior with that prior.
    """
    pair = counterpart_of(cfg)
    if pair is None:
        analysis, drawn = priors_of(cfg)
    elif cfg.prior == "implied":
        rates = joint_rates_of(cfg, cfg.implied_prior_sources) if implied is None else implied
        analysis, drawn = rates.prior_by_z, FlatPrior()
    else:
        analysis, drawn = priors_of(cfg)[0], FlatPrior()
    return dict(
        network=network_of(cfg),
        population=population_of(cfg),
        prior=analysis,
        inclination=drawn,
        cosmo=cosmology_of(cfg),
        snr_threshold=cfg.threshold,
        method=cfg.method,
        batch_size=batch_size,
        metadata={"configuration": cfg.to_dict(), "seed": cfg.seed, "jaxsiren": version("jaxsiren")},
        counterpart=pair,
        nuisance_prior=cfg.nuisance_widths,
        error_budget=error_budget_of(cfg),
        sky_areas=cfg.sky_areas,
    )


def simulate(cfg: Configuration, *, progress=None, batch_size: int | None = None, implied=None) -> Catalog:
    """The catalog of a configuration (seeded by ``cfg.seed``); see `_simulation_arguments`.

    `implied`: for prior "implied", the configuration's `JointRates` if already computed
    (they must be ``joint_rates_of(cfg, cfg.implied_prior_sources)``; see
    `same_joint_rates`), so the prior is not estimated twice.
    """
    args = _simulation_arguments(cfg, batch_size, implied)
    return simulate_catalog(jax.random.key(cfg.seed), n_events=cfg.n_events, progress=progress, **args)


def simulate_stream(
    cfg: Configuration,
    out,
    *,
    part_size: int = DEFAULT_PART_SIZE,
    progress=None,
    batch_size: int | None = None,
) -> StreamedCatalog:
    """The catalog of a configuration streamed into the folder `out` in parts of
    `part_size` events (`jaxsiren.sirens.stream`): memory of one part, resumed if interrupted."""
    args = _simulation_arguments(cfg, batch_size)
    return stream_catalog(
        out,
        jax.random.key(cfg.seed),
        n_events=cfg.n_events,
        part_size=part_size,
        settings={"configuration": cfg.to_dict(), "batch_size": batch_size},
        progress=progress,
        **args,
    )


def theory_redshift_curve(cfg: Configuration, n: int = 401) -> tuple[np.ndarray, np.ndarray]:
    """(z, P(z)) of a configuration's population on (0, z_max) (paper Eq. redshift distribution)."""
    table = redshift_table(cosmology_of(cfg), population_of(cfg))
    z = np.linspace(0.0, cfg.z_max, n)
    return z, np.interp(z, np.asarray(table.z), np.asarray(table.pdf))


def lensing_curve(z: np.ndarray) -> np.ndarray:
    """sigma_lens/d_L as a function of z (the distance cancels)."""
    return np.asarray(lensing_error(jnp.asarray(z), 1.0))


def fiducial_distance_curve(cfg: Configuration, z: np.ndarray) -> np.ndarray:
    return np.asarray(luminosity_distance(cosmology_of(cfg), jnp.asarray(z)))


def _bootstrap(x: np.ndarray, stat, n: int = 400, seed: int = 0) -> float:
    rng = np.random.default_rng(seed)
    return float(np.std([stat(x[rng.integers(0, x.size, x.size)]) for _ in range(n)]))


def compare_catalog_statistics(catalogs: dict[str, Catalog]) -> list[dict]:
    """Acceptance rates and SNR (mean, std) beside the paper's, with Monte-Carlo scatter.

    Scatter: binomial for the acceptance rate, bootstrap over events for the SNR moments.
    `pull` is (ours - paper)/scatter.
    """
    rows = []
    for name, cat in catalogs.items():
        paper = PAPER.get(name, {})
        p = cat.acceptance_rate
        ours = {"acceptance_rate": p, "snr_mean": float(np.mean(cat.snr)), "snr_std": float(np.std(cat.snr))}
        scatter = {
            "acceptance_rate": float(np.sqrt(p * (1 - p) / cat.n_drawn)),
            "snr_mean": _bootstrap(cat.snr, np.mean),
            "snr_std": _bootstrap(cat.snr, np.std),
        }
        for quantity, value in ours.items():
            ref = paper.get(quantity)
            rows.append(
                {
                    "configuration": name,
                    "quantity": quantity,
                    "ours": value,
                    "scatter": scatter[quantity],
                    "paper": ref,
                    "pull": None if ref is None else (value - ref) / scatter[quantity],
                }
            )
    return rows


def markdown_table(rows: list[dict]) -> str:
    """Rows of `compare_*` functions as a markdown table."""
    out = [
        "| configuration | quantity | ours | MC scatter | paper | (ours-paper)/scatter |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        paper = "-" if r["paper"] is None else f"{r['paper']:.4g}"
        pull = "-" if r["pull"] is None else f"{r['pull']:+.1f}"
        cells = [r["configuration"], r["quantity"], f"{r['ours']:.4g}", f"{r['scatter']:.2g}", paper, pull]
        out.append("| " + " | ".join(cells) + " |")
    return "\n".join(out)


# --- Lambda-CDM from the catalogs (paper Sec. 3.3) and the further comparisons (Sec. 5) ---

PAPER_LCDM = {
    "A": {"sigma_H0_over_H0": 0.0066, "sigma_Om": 0.010, "n_events_for_1pct_H0": 500,
          "mcmc": {"H0": [68.37, 0.38], "Om": [0.2955, 0.0097]},
          "mcmc_sigma0": {"H0": [67.93, 0.45], "Om": [0.304, 0.010]}},
    "B": {"sigma_H0_over_H0": 0.0037, "sigma_Om": 0.006, "n_events_for_1pct_H0": 200,
          "mcmc": {"H0": [67.74, 0.24], "Om": [0.3096, 0.0065]},
          "mcmc_sigma0": {"H0": [67.71, 0.43], "Om": [0.311, 0.011]}},
    "C": {"sigma_H0_over_H0": 0.0076, "sigma_Om": 0.013, "n_events_for_1pct_H0": 600,
          "mcmc": {"H0": [66.88, 0.53], "Om": [0.329, 0.015]},
          "mcmc_sigma0": {"H0": [67.72, 0.56], "Om": [0.308, 0.017]}},
    "D": {"sigma_H0_over_H0": 0.0049, "sigma_Om": 0.010, "n_events_for_1pct_H0": 300,
          "mcmc": {"H0": [67.21, 0.35], "Om": [0.326, 0.011]},
          "mcmc_sigma0": {"H0": [67.17, 0.65], "Om": [0.327, 0.020]}},
}  # fmt: skip
# (sigma_H0/H0, sigma_Om) of the further comparisons, keyed by preset name.
PAPER_FURTHER = {
    "A-measured": (0.0074, 0.011), "B-measured": (0.0037, 0.006),
    "C-measured": (0.0084, 0.014), "D-measured": (0.0051, 0.010),
    "B-hopkins": (0.00295, 0.0057), "B-kistler": (0.00349, 0.0064), "B": (0.00367, 0.0064),
    "B-jet": (0.0034, 0.006), "D-jet": (0.0058, 0.011),
}  # fmt: skip


def fisher_summary(cat: Catalog | StreamedCatalog, cfg: Configuration, errors: str = "total") -> dict:
    """sigma(H0)/H0 and sigma(Om) of the Lambda-CDM Fisher matrix of all events (of a
    catalog, or of a streamed one, read column by column)."""
    cosmo = cosmology_of(cfg)
    if isinstance(cat, StreamedCatalog):
        if errors != "total":
            raise ValueError(f"a streamed catalog's Fisher summary uses errors='total', got {errors!r}")
        z, sigma = cat.column("z"), cat.column("sigma_tot")
    else:
        z, _, sigma = catalog_data(cat, errors)
    s = np.asarray(fisher_sigmas(cosmo, z, sigma))
    return {"sigma_H0_over_H0": float(s[0] / cfg.H0), "sigma_Om": float(s[1])}


SKY_QUANTILES = (0.1, 0.5, 0.9)
SKY_LIMITS_DEG2 = (1.0, 10.0, 100.0)


def sky_area_summary(cat: Catalog | StreamedCatalog) -> dict:
    """Quantiles of the catalog's 90% sky areas [deg^2] and the fractions below 1, 10 and
    100 deg^2; empty for a catalog simulated without sky areas."""
    if isinstance(cat, StreamedCatalog):
        area = cat.column("omega90") if cat.has_sky_areas else None
    else:
        area = cat.omega90
    if area is None:
        return {}
    area = np.asarray(area)
    return {
        "omega90_deg2_quantiles": {f"{q:g}": float(np.quantile(area, q)) for q in SKY_QUANTILES},
        "omega90_fraction_below_deg2": area_fraction_below(area, SKY_LIMITS_DEG2),
    }


MARGINALISATIONS = {
    "paper": None,
    "sky known": {"theta": 0.0, "phi": 0.0},
    "sky free": {},
}
"""The nuisance priors compared in the report: the paper's (every parameter but (d_L, v)
known), (psi, phi_c, t_c, M_c, eta) marginalised with the sky known from the
counterpart, and all seven marginalised."""
Z_BINS = (0.0, 0.5, 1.0, 2.0, 3.0, 5.0)


def exact_check(cat: Catalog, cfg: Configuration, fim=None) -> dict:
    """The d_L errors of `cfg.method` against the exact posterior of the same (d_L, v)
    blocks (`fim`, default the catalog's own): the ratio's quantiles, the events beyond
    `FISHER_TOLERANCE`, and sigma(H0)/H0 rerun with the exact errors (the rest of the
    budget unchanged), the events at sigma_dL/d_L >= `UNINFORMATIVE` left out and
    counted. The d_L prior: comoving volume of `cfg`."""
    cosmo = cosmology_of(cfg)
    analysis = priors_of(cfg)[0]
    fim = cat.fisher if fim is None else fim
    dprior = DistancePrior.comoving(cosmo)
    ratio, exact = (np.asarray(x) for x in fisher_validity(fim, cat.dl, cat.v, analysis, dprior, cfg.method))
    rel = exact / cat.dl
    use = rel < UNINFORMATIVE
    sigma = np.asarray(total_error(exact, cat.sigma_lens, cat.sigma_pv, cat.sigma_redshift))[use]
    s = np.asarray(fisher_sigmas(cosmo, cat.z[use], sigma)) if use.sum() >= 2 else np.full(2, np.inf)
    return {
        "ratio_quantiles": {f"{q:g}": float(np.quantile(ratio, q)) for q in (0.05, 0.5, 0.95)},
        "n_beyond_tolerance": int(np.sum(np.abs(ratio - 1.0) > FISHER_TOLERANCE)),
        "n_events": int(ratio.size),
        "mean_sigma_dl_over_dl_exact": float(np.mean(np.minimum(rel, UNINFORMATIVE))),
        "sigma_H0_over_H0_exact": float(s[0] / cfg.H0),
        "n_uninformative": int(np.sum(~use)),
    }


def marginalised_comparison(cat: Catalog, cfg: Configuration, exact: bool = True) -> dict:
    """sigma_dL/d_L per redshift bin and sigma(H0)/H0 of one catalog's events, for each of
    `MARGINALISATIONS` (the same events and prior; only the Fisher changes), and with
    `exact` each block's `exact_check`."""
    net, cosmo = network_of(cfg), cosmology_of(cfg)
    analysis = priors_of(cfg)[0]
    ev = jax.tree.map(jnp.asarray, cat.params)
    every = waveform_parameters(net)
    full = fisher_matrix(ev, net, every)
    out = {}
    for label, nuisance in MARGINALISATIONS.items():
        if nuisance is None:
            fim, flagged = jnp.asarray(cat.fisher), 0
        else:
            m = marginal_fisher(full, every, PAPER_PARAMETERS, nuisance)
            fim, flagged = m.fim, int(np.sum(np.asarray(m.ill_conditioned)))
        err = np.asarray(distance_error(fim, ev.dl, ev.v, analysis, cfg.method).sigma)
        sigma = np.asarray(total_error(err, cat.sigma_lens, cat.sigma_pv, cat.sigma_redshift))
        s = np.asarray(fisher_sigmas(cosmo, cat.z, sigma))
        rel = err / cat.dl
        bins = np.digitize(cat.z, Z_BINS) - 1
        out[label] = {
            "sigma_H0_over_H0": float(s[0] / cfg.H0),
            "sigma_Om": float(s[1]),
            "mean_sigma_dl_over_dl": float(np.mean(rel)),
            "sigma_dl_over_dl_by_z": [
                float(np.median(rel[bins == b])) if np.any(bins == b) else None
                for b in range(len(Z_BINS) - 1)
            ],
            "ill_conditioned": flagged,
            **({"exact": exact_check(cat, cfg, fim)} if exact else {}),
        }
    return out


def lcdm_analysis(
    cat: Catalog, cfg: Configuration, *, n_resample: int = 200, nuts: dict | None = None
) -> dict:
    """The paper's Lambda-CDM results for one catalog: Fisher errors, subsets of 100 N events,
    events needed for 1% on H0 (median and scatter over subset draws), and NUTS posteriors
    with sigma_tot and with 2 d_L/rho (in quadrature with lensing)."""
    cosmo = cosmology_of(cfg)
    key = jax.random.key(cfg.seed + 1000)
    z, d_obs, sigma = catalog_data(cat, "total")
    n = len(cat)
    sizes = tuple(int(round(x)) for x in np.linspace(n / 10, n, 10))
    subsets = subset_errors(key, cosmo, z, sigma, sizes=sizes, n_resample=n_resample)
    n1 = events_for_precision(subsets.sizes, subsets.sigmas[..., 0] / cfg.H0)
    out = {
        **fisher_summary(cat, cfg),
        "n_events_for_1pct_H0": float(np.median(n1)),
        "n_events_for_1pct_H0_scatter": float(np.std(n1)),
        "subsets": subsets,
    }
    for label, errors in (("mcmc", "total"), ("mcmc_sigma0", "sigma0")):
        zz, dd, ss = catalog_data(cat, errors)
        out[label] = sample_posterior(jax.random.fold_in(key, len(label)), cosmo, zz, dd, ss, **(nuts or {}))
    out["fisher_sigma0"] = fisher_summary(cat, cfg, "sigma0")
    return out


# --- H(z) by Gaussian processes (paper Sec. 3.4) ------------------------------------------

PAPER_GP = {
    "A": {"gp_z_10pct": 3.12},
    "B": {"gp_z_10pct": 3.34},
    "C": {"gp_z_10pct": 2.37, "gp_z_departure": 1.90},
    "D": {"gp_z_10pct": 2.53, "gp_z_departure": 2.15},
}
N_GP_GRID = 200


def gp_analysis(cat: Catalog, cfg: Configuration, *, n_starts: int = 4) -> dict:
    """GP reconstruction of d_L, d_L' and H(z) from a catalog, the 10% depth and the
    redshift beyond which the fiducial Lambda-CDM stays outside the 1-sigma band."""
    fit = fit_gp(cat.z, cat.d_obs, cat.sigma_tot, n_starts=n_starts)
    zg = jnp.linspace(0.0, float(np.max(cat.z)), N_GP_GRID)
    rec = reconstruct(fit, zg)
    h = hubble_from_distances(rec)
    model = hubble_parameter(cosmology_of(cfg), zg)
    z_low = float(np.min(cat.z))  # below the lowest event the GP extrapolates
    return {
        "fit": fit,
        "hubble": h,
        "model": np.asarray(model),
        "gp_z_10pct": depth_of_precision(h, z_from=z_low),
        "gp_z_departure": departure_redshift(h, model, z_from=z_low),
    }


def ohd_analysis(z_max: float = 2.5) -> dict:
    """The OHD compilation reconstructed directly with the same GP (no derivative)."""
    z, hz, sig = load_ohd()
    fit = fit_gp(z, hz, sig)
    rec = reconstruct(fit, jnp.linspace(0.0, z_max, N_GP_GRID), derivative=False)
    return {"data": (z, hz, sig), "fit": fit, "hubble": hubble_direct(rec)}
