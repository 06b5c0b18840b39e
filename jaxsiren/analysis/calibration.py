r"""Jet models calibrated on the bursts we observe: GRB 170817A and the short-GRB rates of
Fermi-GBM and Swift-BAT, fitted jointly with the local BNS rate.

A jet family (`FAMILIES`: the Gaussian jet of GW170817, the quasi-universal power-law jet
of Salafia et al. 2023) has free parameters, each with the prior its source gives (or
none). The fit minimises

$\chi^2 = \sum_i [(\ln m_i(y) - \ln o_i)/\sigma_i]^2 + \sum_k [(y_k - \mu_k)/s_k]^2$

over the parameters y (logarithms of the positive ones) with optimistix's
Levenberg-Marquardt: m_i are the model's GRB 170817A luminosity and peak energy at 20 deg
and its BNS-origin short-GRB rates in each instrument (`grb_sky.grb_sky_rate`, smooth in
every parameter), o_i the observations times the BNS fraction (`OBSERVED`), and the second
sum the priors. The fit's covariance is (J^T J)^-1 of the whitened residuals at the
optimum; every model value carries its error from it.

A fit that cannot meet its targets says so (`Calibration.problems`): a pull beyond 3, a
chi^2 whose p-value is below 1e-3, or a failed check of the issue's requirements
(`Calibration.checks`). `calibrate(..., strict=True)` raises instead.
"""

import dataclasses
import functools
import math
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from jax.scipy.special import gammaincc

from jaxsiren._checks import require_x64
from jaxsiren.cosmology import Cosmology, FlatLambdaCDM
from jaxsiren.sirens.counterpart import (
    GRB170817A_E_PEAK_KEV,
    GRB170817A_L_ISO,
    GW170817_VIEW_DEG,
    Instrument,
    Jet,
    detection_probability,
    instrument,
    log_profile,
)
from jaxsiren.sirens.population import Population

from .grb_sky import grb_sky_rate

GW170817_DL_MPC = 40.0
"""Distance of GW170817 [Mpc] (Abbott et al. 2017, PRL 119, 161101: 40 +8 -14)."""
GW170817_Z = 0.0098
"""Redshift of NGC 4993 (Abbott et al. 2017, Nature 551, 85)."""


@dataclasses.dataclass(frozen=True)
class Observed:
    """One observed quantity: its value, a log-normal 1-sigma error and where it comes from."""

    name: str
    value: float
    sigma_ln: float
    source: str


OBSERVED = {o.name: o for o in (
    Observed(
        "L_iso(GRB 170817A) [erg/s]", GRB170817A_L_ISO, 0.6 / 1.6,
        "(1.6 +- 0.6)e47 erg/s, 64 ms peak, 1 keV-10 MeV: Goldstein et al. 2017, ApJL 848, L14",
    ),
    Observed(
        "E_p(GRB 170817A) [keV]", GRB170817A_E_PEAK_KEV, 62.0 / 185.0,
        "185 +- 62 keV, main pulse: Goldstein et al. 2017",
    ),
    Observed(
        "Fermi-GBM short GRBs [1/yr]", 2356 / 10.0 * 0.17, 0.15,
        "2,356 GRBs in 10 yr (von Kienlin et al. 2020, ApJ 893, 46) [A], ~17% with T90 < 2 s "
        "[S]; error 15%: our assumption for the short fraction",
    ),
    Observed(
        "Swift-BAT short GRBs [1/yr]", 476 / 5.006 * 0.09, 0.15,
        "476 GRBs from 2004 Dec 19 to 2009 Dec 21, 8% short and 2% short with extended "
        "emission (Sakamoto et al. 2011, ApJS 195, 2) [A]: 9% +- 15% (our reading)",
    ),
)}  # fmt: skip
"""The observations every calibrated preset must reproduce, by name."""

RATE_INSTRUMENTS = {"Fermi-GBM short GRBs [1/yr]": "Fermi-GBM", "Swift-BAT short GRBs [1/yr]": "Swift-BAT"}
BNS_FRACTION = 0.8
"""Fraction of the observed short GRBs that BNS mergers make (the rest: NSBH mergers and
collapsars with T90 < 2 s). Our assumption; `calibrate(bns_fraction=...)` sets it."""
LOCAL_RATE_PRIOR = (math.log(130.0), math.log(1700.0 / 10.0) / 4.0)
"""ln R0 prior (mean, sigma): the LVK range 10-1700 Gpc^-3 yr^-1 (Abbott et al. 2023, PRX 13,
011048, as cited by Ronchini et al. 2022) read as +-2 sigma in ln R0: our assumption."""


@dataclasses.dataclass(frozen=True)
class Parameter:
    """A fitted coordinate, its starting value and its Gaussian prior (None: flat)."""

    name: str
    start: float
    prior: tuple[float, float] | None
    source: str


@dataclasses.dataclass(frozen=True)
class Family:
    """A jet family: its free parameters and the jet they make."""

    name: str
    parameters: tuple[Parameter, ...]
    build: Callable[[dict], Jet]

    def coordinates(self, jet: Jet, local_rate: float) -> np.ndarray:
        """The fitted coordinates of a jet of this family and R0 (inverse of `build`)."""
        values = {"local_rate": float(local_rate)}
        out = []
        for q in self.parameters:
            attr = q.name[3:] if q.name.startswith("ln_") else q.name
            x = values["local_rate"] if attr == "local_rate" else float(getattr(jet, attr))
            out.append(math.log(x) if q.name.startswith("ln_") else x)
        return np.array(out)

    def published(self) -> tuple[Jet, float]:
        """The jet and R0 before calibration: each parameter at its source's value (the
        starting point of the fit; R0 = 300, `rates.DEFAULT_LOCAL_RATE`)."""
        p = {q.name: q.start for q in self.parameters}
        return self.build(p), math.exp(p["ln_local_rate"])


def _ln(x):
    return math.log(x)


def _gaussian(p) -> Jet:
    return Jet(
        "gaussian", jnp.exp(p["ln_theta_c"]), jnp.exp(p["ln_l_core"]),
        e_peak_kev=jnp.exp(p["ln_e_peak_kev"]), e_peak_slope=p["e_peak_slope"],
    )  # fmt: skip


def _power_law(p) -> Jet:
    return Jet(
        "power_law", jnp.exp(p["ln_theta_c"]), jnp.exp(p["ln_l_core"]), alpha_l=p["alpha_l"],
        lf_slope=p["lf_slope"], e_peak_kev=jnp.exp(p["ln_e_peak_kev"]), e_peak_slope=p["e_peak_slope"],
    )  # fmt: skip


_EP_PRIOR = Parameter(
    "ln_e_peak_kev", _ln(1000.0), (_ln(1000.0), _ln(2.0)),
    "on-axis rest-frame E_p 1 MeV within x2: our assumption",
)  # fmt: skip
_R0 = Parameter("ln_local_rate", _ln(300.0), LOCAL_RATE_PRIOR, "LVK range (LOCAL_RATE_PRIOR)")

FAMILIES = {
    "gaussian-gw170817": Family(
        "gaussian-gw170817",
        (
            Parameter("ln_theta_c", _ln(math.radians(4.7)), (_ln(math.radians(4.7)), 1.1 / 4.7),
                      "4.7 +- 1.1 deg: Howell et al. 2019 (MNRAS 485, 1435), as the paper quotes"),
            Parameter("ln_l_core", _ln(1.6e47) + 0.5 * (20.0 / 4.7) ** 2, None, "free"),
            _EP_PRIOR,
            Parameter("e_peak_slope", math.log(GRB170817A_E_PEAK_KEV / 1000.0) / (-0.5 * (20.0 / 4.7) ** 2),
                      None, "free"),
            _R0,
        ),
        _gaussian,
    ),
    "power-law-salafia2023": Family(
        "power-law-salafia2023",
        (
            # Salafia, Ravasio, Ghirlanda & Mandel 2023 (A&A 680, A45; arXiv:2306.15488) [A]:
            # 90% intervals, read as +-1.645 sigma (in ln for the scales).
            Parameter("ln_theta_c", _ln(math.radians(2.1)), (_ln(math.radians(2.1)), 0.57),
                      "2.1 +2.4 -1.4 deg (90%): Salafia et al. 2023"),
            Parameter("alpha_l", 4.7, (4.7, 0.79), "4.7 +1.2 -1.4 (90%): Salafia et al. 2023"),
            Parameter("ln_l_core", _ln(5e51), (_ln(5e51), 0.51),
                      "L* 5 +11 -2 e51 erg/s: Salafia et al. 2023"),
            Parameter("lf_slope", 3.2, (3.2, 0.33), "A = 3.2 +0.7 -0.4: Salafia et al. 2023"),
            _EP_PRIOR,
            Parameter("e_peak_slope", 0.4, (0.4, 0.2),
                      "E_p ~ L^(0.4 +- 0.2): Salafia et al. 2023; applied along the profile: our reading"),
            _R0,
        ),
        _power_law,
    ),
}  # fmt: skip
"""The jet families `calibrate` fits, by preset name."""


def _log_l_iso_20(jet: Jet):
    """ln L_iso [erg/s] at GW170817's viewing angle: the median of the luminosity function."""
    log_l = jnp.log(jet.l_core) + log_profile(jet, math.radians(GW170817_VIEW_DEG))
    if jet.lf_slope is not None:  # median of p(L_c) ~ L_c^-A above l_core
        log_l = log_l + jnp.log(2.0) / (jet.lf_slope - 1.0)
    return log_l


def _log_e_peak_20(jet: Jet):
    return jnp.log(jet.e_peak_kev) + jet.e_peak_slope * log_profile(jet, math.radians(GW170817_VIEW_DEG))


def model_values(jet: Jet, local_rate, cosmo: Cosmology, population: Population) -> dict:
    """ln of each `OBSERVED` quantity in the model (rates: BNS-origin bursts per year)."""
    out = {
        "L_iso(GRB 170817A) [erg/s]": _log_l_iso_20(jet),
        "E_p(GRB 170817A) [keV]": _log_e_peak_20(jet),
    }
    for key, name in RATE_INSTRUMENTS.items():
        out[key] = jnp.log(grb_sky_rate(jet, instrument(name), cosmo, population, local_rate))
    return out


def gw170817_detection_probability(jet: Jet, inst: Instrument) -> float:
    """P_det of a GRB 170817A twin (40 Mpc, z = 0.0098, 20 deg) in `inst`, in view."""
    v = math.cos(math.radians(GW170817_VIEW_DEG))
    return float(detection_probability(jet, inst, GW170817_Z, GW170817_DL_MPC, v, in_view=False))


@dataclasses.dataclass(frozen=True)
class Calibration:
    """A fitted jet family: parameters with errors, model against observation, checks."""

    family: str
    values: dict
    """Best-fit value of each fitted coordinate."""
    errors: dict
    """1-sigma error of each coordinate, from (J^T J)^-1."""
    table: list
    """Per observation: name, observed, target (x BNS fraction for rates), model, model error
    factor (x/÷), pull, source."""
    priors: list
    """Per parameter with a prior: name, fit, prior mean, prior sigma, pull."""
    chi2: float
    dof: int
    p_value: float
    checks: dict
    """The issue's requirements, each True or False (module docstring)."""
    jet: Jet
    local_rate: float
    """Fitted R0 [Gpc^-3 yr^-1]."""
    converged: bool

    @property
    def problems(self) -> list[str]:
        """What the fit did not meet, in words (empty: a good fit)."""
        out = [] if self.converged else ["the optimiser did not converge"]
        out += [f"{r['name']}: pull {r['pull']:+.1f}" for r in self.table + self.priors if abs(r["pull"]) > 3]
        if self.p_value < 1e-3:
            out.append(f"chi2 = {self.chi2:.1f} for {self.dof} dof (p = {self.p_value:.1e})")
        out += [f"check failed: {k}" for k, ok in self.checks.items() if not ok]
        return out

    def to_dict(self) -> dict:
        return {
            "family": self.family, "values": self.values, "errors": self.errors,
            "table": self.table, "priors": self.priors, "chi2": self.chi2, "dof": self.dof,
            "p_value": self.p_value, "checks": self.checks, "local_rate_Gpc3_yr": self.local_rate,
            "problems": self.problems,
        }  # fmt: skip


def calibrate(
    family: str,
    *,
    cosmo: Cosmology | None = None,
    population: Population | None = None,
    bns_fraction: float = BNS_FRACTION,
    observed: dict[str, Observed] | None = None,
    strict: bool = False,
    max_steps: int = 200,
) -> Calibration:
    """Fit a jet family (`FAMILIES`) and R0 to the observed sky (module docstring).

    `observed` replaces any of `OBSERVED` (same keys). `strict`: raise ValueError listing
    `Calibration.problems` if the targets cannot be met.
    """
    require_x64("jaxsiren.calibrate")
    if family not in FAMILIES:
        raise ValueError(f"unknown jet family {family!r}; families are {sorted(FAMILIES)}")
    if not 0 < bns_fraction <= 1:
        raise ValueError(f"bns_fraction must be in (0, 1], got {bns_fraction}")
    obs = dict(OBSERVED)
    for k, o in (observed or {}).items():
        if k not in OBSERVED:
            raise ValueError(f"unknown observation {k!r}; observations are {sorted(OBSERVED)}")
        if not (o.value > 0 and o.sigma_ln > 0 and math.isfinite(o.value)):
            raise ValueError(f"observation {k!r} needs value > 0 and sigma_ln > 0, got {o}")
        obs[k] = o
    fam = FAMILIES[family]
    cosmo = FlatLambdaCDM(H0=67.66, Om=0.31) if cosmo is None else cosmo
    population = Population() if population is None else population
    names = [p.name for p in fam.parameters]
    keys = list(OBSERVED)
    target = {k: math.log(o.value * (bns_fraction if k in RATE_INSTRUMENTS else 1.0)) for k, o in obs.items()}
    sigma = jnp.array([obs[k].sigma_ln for k in keys])
    args = (jnp.array([target[k] for k in keys]), sigma, cosmo, population)
    residuals = _residuals(family)
    y0 = jnp.array([p.start for p in fam.parameters])
    sol = optx.least_squares(
        residuals, optx.LevenbergMarquardt(rtol=1e-8, atol=1e-8), y0, args, max_steps=max_steps, throw=False
    )
    y = sol.value
    converged = bool(sol.result == optx.RESULTS.successful)
    r = np.asarray(residuals(y, args))
    jac = np.asarray(jax.jacfwd(residuals)(y, args))
    cov = np.linalg.inv(jac.T @ jac)
    # The observations' rows are (ln model - ln target) / sigma: the model and its Jacobian
    # are those rows times sigma, not a second evaluation.
    n_obs, s = len(keys), np.asarray(sigma)
    m = r[:n_obs] * s + np.asarray(args[0])
    jm = jac[:n_obs] * s[:, None]
    sig_m = np.sqrt(np.einsum("ij,jk,ik->i", jm, cov, jm))
    chi2 = float(np.sum(r**2))
    dof = len(r) - len(names)
    p_value = float(gammaincc(dof / 2.0, chi2 / 2.0)) if dof > 0 else 1.0
    table = [
        {
            "name": k, "observed": obs[k].value, "target": math.exp(target[k]), "model": float(np.exp(m[i])),
            "model_error_factor": float(np.exp(sig_m[i])), "pull": float(r[i]), "source": obs[k].source,
        }
        for i, k in enumerate(keys)
    ]  # fmt: skip
    with_prior = [(i, p) for i, p in enumerate(fam.parameters) if p.prior is not None]
    priors = [
        {"name": p.name, "fit": float(y[i]), "mean": p.prior[0], "sigma": p.prior[1],
         "pull": float(r[len(keys) + j]), "source": p.source}
        for j, (i, p) in enumerate(with_prior)
    ]  # fmt: skip
    jet, r0 = _unpack(fam, y)
    jet = jax.tree.map(lambda x: float(x) if isinstance(x, jax.Array) else x, jet)
    checks = _checks(jet, table, obs)
    return _finish(
        Calibration(
            family=family,
            values={n: float(v) for n, v in zip(names, y, strict=True)},
            errors={n: float(s) for n, s in zip(names, np.sqrt(np.diag(cov)), strict=True)},
            table=table, priors=priors, chi2=chi2, dof=dof,
            p_value=p_value, checks=checks, jet=jet, local_rate=float(r0),
            converged=converged,
        ),
        strict,
    )  # fmt: skip


def _unpack(fam: Family, y):
    p = dict(zip([q.name for q in fam.parameters], y, strict=True))
    return fam.build(p), jnp.exp(p["ln_local_rate"])


@functools.cache
def _residuals(family: str):
    """The whitened residuals of a family as a function of (y, args): one per family, so a
    second fit (other targets, cosmology or population) reuses the compiled programs."""
    fam = FAMILIES[family]
    keys = list(OBSERVED)
    with_prior = [(i, p) for i, p in enumerate(fam.parameters) if p.prior is not None]
    mean = np.array([p.prior[0] for _, p in with_prior])
    width = np.array([p.prior[1] for _, p in with_prior])
    index = np.array([i for i, _ in with_prior])

    def residuals(y, args):
        target, sigma, cosmo, population = args
        jet, r0 = _unpack(fam, y)
        m = model_values(jet, r0, cosmo, population)
        model = jnp.stack([m[k] for k in keys])
        return jnp.concatenate([(model - target) / sigma, (y[index] - mean) / width])

    return residuals


def ratio_range(obs: dict | None = None) -> tuple[float, float]:
    """The observed GBM/BAT short-GRB ratio's 2-sigma range (the two rates' errors in quadrature)."""
    o_gbm, o_bat = ((obs or OBSERVED)[k] for k in RATE_INSTRUMENTS)
    width = 2.0 * math.hypot(o_gbm.sigma_ln, o_bat.sigma_ln)
    return tuple(o_gbm.value / o_bat.value * math.exp(s * width) for s in (-1, 1))


def _checks(jet: Jet, table: list, obs: dict) -> dict:
    """The issue's requirements (a) and (b) of a fitted jet (module docstring)."""
    row = {r["name"]: r["model"] for r in table}
    lum = row["L_iso(GRB 170817A) [erg/s]"] / GRB170817A_L_ISO
    ep = row["E_p(GRB 170817A) [keV]"] / GRB170817A_E_PEAK_KEV
    gbm, bat = (row[k] for k in RATE_INSTRUMENTS)
    o_gbm, o_bat = (obs[k].value for k in RATE_INSTRUMENTS)
    lo, hi = ratio_range(obs)
    p_gbm = gw170817_detection_probability(jet, instrument("Fermi-GBM"))
    return {
        "L_iso(20 deg) within x2 of GRB 170817A's": 0.5 <= lum <= 2.0,
        "E_p(20 deg) within x2 of GRB 170817A's": 0.5 <= ep <= 2.0,
        "GRB 170817A twin: P_det(Fermi-GBM) >= 0.5": p_gbm >= 0.5,
        "BNS-origin GBM rate <= all short GRBs GBM sees": gbm <= o_gbm,
        "BNS-origin BAT rate <= all short GRBs BAT sees": bat <= o_bat,
        "GBM/BAT ratio within the observed range (2 sigma)": lo <= gbm / bat <= hi,
    }


def assess(
    jet: Jet, local_rate: float, *, cosmo: Cosmology | None = None, population: Population | None = None
) -> tuple[list, dict]:
    """Model against observation for a given jet and R0, no fit: (table, checks) as in
    `Calibration` (without errors and pulls); how a shipped preset is held to the sky."""
    cosmo = FlatLambdaCDM(H0=67.66, Om=0.31) if cosmo is None else cosmo
    population = Population() if population is None else population
    m = model_values(jet, local_rate, cosmo, population)
    table = [
        {"name": k, "observed": o.value, "model": float(jnp.exp(m[k])), "source": o.source}
        for k, o in OBSERVED.items()
    ]
    return table, _checks(jet, table, OBSERVED)


def _finish(cal: Calibration, strict: bool) -> Calibration:
    if strict and cal.problems:
        raise ValueError(f"calibration of {cal.family!r} cannot meet its targets: " + "; ".join(cal.problems))
    return cal


__all__ = [
    "BNS_FRACTION",
    "FAMILIES",
    "OBSERVED",
    "Calibration",
    "Observed",
    "assess",
    "calibrate",
    "model_values",
    "ratio_range",
]
