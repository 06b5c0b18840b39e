"""A `Configuration` made into physics objects: its network, population, priors and cosmology.

The one place where TOML-level names (network and site names, curve names or files,
angles in degrees) become `Network`, `Population`, `Prior` and `Cosmology` pytrees. Errors
name the configuration field they came from.
"""

import dataclasses
import math

import jax

from jaxsiren.analysis.host_step import HOST_SOURCES
from jaxsiren.analysis.rates import IMPLIED_PRIOR_SOURCES, JointRates, joint_rates
from jaxsiren.analysis.redshift_selection import RedshiftSelection, redshift_selection
from jaxsiren.analysis.selection import GWSelection, gw_selection
from jaxsiren.cosmology import FlatLambdaCDM
from jaxsiren.gw.detectors import SITES, Site, site_detectors
from jaxsiren.gw.duty_cycle import with_duty_cycle
from jaxsiren.gw.network import Network, network
from jaxsiren.gw.psd import load_noise_curve, noise_curve
from jaxsiren.sirens.counterpart import Instrument, Jet, instrument, jet
from jaxsiren.sirens.error_budget import ErrorBudget
from jaxsiren.sirens.host import HostModel
from jaxsiren.sirens.population import SFR_MODELS, FiducialSFR, Population
from jaxsiren.sirens.priors import FaceOnPrior, JetPrior, MeasuredVPrior, Prior
from jaxsiren.study.config import Configuration, NetworkSpec


def error_budget_of(cfg: Configuration) -> ErrorBudget:
    """The configuration's ``[error_budget]`` (default: the paper's, lensing alone)."""
    return ErrorBudget(**(cfg.error_budget or {}))


def cosmology_of(cfg: Configuration) -> FlatLambdaCDM:
    return FlatLambdaCDM(H0=cfg.H0, Om=cfg.Om)


def population_of(cfg: Configuration) -> Population:
    sfr = FiducialSFR(pop3=cfg.pop3) if cfg.sfr == "fiducial" else SFR_MODELS[cfg.sfr]()
    return Population(
        sfr=sfr, mass_mean=cfg.mass_mean, mass_std=cfg.mass_std, z_max=cfg.z_max,
        spin_max=cfg.spin_max or 0.0, lambda_14=cfg.lambda_14 or 0.0,
    )  # fmt: skip


def priors_of(cfg: Configuration) -> tuple[Prior, Prior]:
    """(analysis prior, distribution the true v is drawn from) of a configuration."""
    return priors_from(cfg.prior, cfg.sigma_v, cfg.jet_width)


def priors_from(kind: str, sigma_v, sigma_iota) -> tuple[Prior, Prior]:
    """(analysis prior, drawn prior) of a prior kind ("face_on", "measured_v", "jet");
    the widths may be traced (the design's knobs). "implied" is computed from a jet model
    and an instrument by `jaxsiren.analysis.rates.joint_rates` (see `jaxsiren.study.pipeline.simulate`)."""
    if kind == "implied":
        raise ValueError(
            'prior "implied" is computed from the jet and instrument: use jaxsiren.joint_rates(...).prior'
        )
    if kind == "jet":
        jet = JetPrior(sigma_iota)
        return jet, jet
    face_on = FaceOnPrior(sigma_v)
    if kind == "measured_v":
        return MeasuredVPrior(sigma_v), face_on
    return face_on, face_on


def counterpart_of(cfg: Configuration) -> tuple[Jet, Instrument] | None:
    """(jet, instrument) of a configuration with a GRB counterpart model, else None."""
    if cfg.jet is None:
        return None
    return jet(cfg.jet), instrument(cfg.instrument)


def _rates_key(cfg: Configuration):
    return jax.random.fold_in(jax.random.key(cfg.seed), 7)


def gw_selection_of(cfg: Configuration, n_sources: int = IMPLIED_PRIOR_SOURCES, **grid) -> GWSelection:
    """The sources and SNRs behind `joint_rates_of` (`jaxsiren.analysis.rates.gw_selection`): one per
    network, cosmology, population and seed, shared by every jet and instrument."""
    return gw_selection(
        _rates_key(cfg),
        network=network_of(cfg, **grid),
        cosmo=cosmology_of(cfg),
        population=population_of(cfg),
        n_sources=n_sources,
    )


def joint_rates_of(
    cfg: Configuration,
    n_sources: int = IMPLIED_PRIOR_SOURCES,
    *,
    selection: GWSelection | None = None,
    host: HostModel | None = None,
    host_sources: int = HOST_SOURCES,
    **grid,
) -> JointRates:
    """Joint GW + GRB rates of a configuration with `jet` and `instrument` (seeded by
    ``cfg.seed``); its ``.prior`` is the configuration's prior "implied". `selection`:
    `gw_selection_of` a configuration differing only in jet and instrument (checked).
    `host`: add the host step (`jaxsiren.analysis.host_step`)."""
    pair = counterpart_of(cfg)
    if pair is None:
        raise ValueError(f"configuration {cfg.name!r} has no jet and instrument")
    return joint_rates(
        _rates_key(cfg),
        network=network_of(cfg, **grid),
        snr_threshold=cfg.threshold,
        jet=pair[0],
        instrument=pair[1],
        cosmo=cosmology_of(cfg),
        population=population_of(cfg),
        local_rate=cfg.effective_local_rate,
        n_sources=n_sources,
        jet_name=cfg.jet,
        selection=selection,
        error_budget=error_budget_of(cfg),
        host=host,
        host_sources=host_sources,
    )


def redshift_selection_of(cfg: Configuration, **grid) -> RedshiftSelection:
    """The selection term of a configuration's GW + GRB-selected sample (`redshift_selection`
    at its fiducial cosmology, seeded by ``cfg.seed``; `grid`: its n_z, n_per_z, ...), for
    ``cosmology_fisher(..., selection=)`` and ``sample_posterior(..., selection=)``."""
    pair = counterpart_of(cfg)
    if pair is None:
        raise ValueError(f"configuration {cfg.name!r} has no jet and instrument")
    return redshift_selection(
        jax.random.fold_in(_rates_key(cfg), 13), network=network_of(cfg), cosmo=cosmology_of(cfg),
        population=population_of(cfg), jet=pair[0], instrument=pair[1], snr_threshold=cfg.threshold, **grid,
    )  # fmt: skip


_NOT_READ_BY_JOINT_RATES = (
    "name", "sigma_v", "prior", "sigma_iota", "n_events", "method", "fisher", "nuisance_prior",
    "implied_prior_sources",
)  # fmt: skip


def same_joint_rates(a: Configuration, b: Configuration) -> bool:
    """Whether `joint_rates_of` (for a given number of sources) gives `a` and `b` the same
    result: they differ only in what it does not read (the analysis prior, method and
    Fisher, the catalog's name and size). A field added to `Configuration` counts as read
    until listed here, so a new knob can never be wrongly shared."""
    try:
        return a.replace(**{f: getattr(b, f) for f in _NOT_READ_BY_JOINT_RATES}) == b
    except ValueError:  # b's analysis fields do not fit a (e.g. no jet): not the same
        return False


def network_of(cfg: Configuration, **grid) -> Network:
    """The configuration's network: a named one, or its ``[[network.detector]]`` list, with
    the configuration's duty cycle on every detector (none: always on)."""
    net = _detectors_of(cfg, **grid)
    return net if cfg.duty_cycle is None else with_duty_cycle(net, cfg.duty_cycle)


def _detectors_of(cfg: Configuration, **grid) -> Network:
    if cfg.waveform is not None:
        grid = {"waveform": cfg.waveform, **grid}
    spec = cfg.network
    if not isinstance(spec, NetworkSpec):
        return network(spec, **grid)
    dets = ()
    for i, d in enumerate(spec.detector):
        where = f"network.detector[{i}]"
        base = SITES[d.site] if d.site is not None else Site(0.0, 0.0, 0.0, "L", "", "user")
        site = dataclasses.replace(
            base,
            **{
                f"{k}_deg" if k != "shape" else k: v
                for k, v in (("latitude", d.latitude), ("longitude", d.longitude), ("gamma", d.gamma),
                             ("shape", d.shape))
                if v is not None
            },
        )  # fmt: skip
        curve_name = d.curve if d.curve is not None else site.curve
        try:
            curve = noise_curve(curve_name) if "/" not in curve_name and "." not in curve_name else None
        except ValueError as exc:
            raise ValueError(f"{where}.curve: {exc}") from None
        if curve is None:
            try:
                curve = load_noise_curve(curve_name, kind="asd")
            except (OSError, ValueError) as exc:
                raise ValueError(f"{where}.curve: {exc}") from None
        name = d.name or d.site or f"D{i + 1}"
        made = site_detectors(site, name=name, curve=curve)
        if not math.isclose(d.noise_scale, 1.0):
            made = tuple(dataclasses.replace(x, noise_scale=d.noise_scale) for x in made)
        dets += made
    return Network(dets, spec.name, f_lower=spec.f_lower, **grid)
