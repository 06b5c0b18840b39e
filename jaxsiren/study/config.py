"""Configurations of a study: frozen, validated dataclasses read from and written to TOML.

No JAX and no physics here: `jaxsiren.study.pipeline` turns a `Configuration` into networks,
priors and populations. The paper's presets are A-D (paper Sec. 2.4) and the variants of
its Sec. 5.
"""

import dataclasses
import math
import tomllib
from pathlib import Path

# Named networks, sites and curves (jaxsiren.gw.network.NETWORKS, detectors.SITES,
# psd.BUILTIN_CURVES: kept equal by tests/test_config.py, since this module imports no JAX).
NETWORKS = ("ET", "ET+CE", "ET-2L", "ET-2L-45", "ET-2L+CE", "ET-2L-45+CE", "ET-Sardinia",
            "ET-Meuse-Rhine", "ET-Sardinia+CE", "ET-Meuse-Rhine+CE", "HLVKI+")  # fmt: skip
SITES = ("ET", "CE-USA", "CE-AUS", "ET-Sardinia", "ET-Meuse-Rhine", "ET-Lusatia", "LIGO-Hanford",
         "LIGO-Livingston", "LIGO-India", "Virgo", "KAGRA")  # fmt: skip
CURVES = ("ET-D", "CE2-40-CBO", "ET-10-XYL", "ET-15-XYL", "CE-40", "CE-20", "A+", "A#", "V+", "K+",
          "Voyager-CBO")  # fmt: skip
SHAPES = ("L", "triangle")
# jaxsiren.gw.approximants.WAVEFORMS (kept equal by tests/test_any_network.py).
WAVEFORMS = ("TaylorF2", "IMRPhenomD", "IMRPhenomXAS", "IMRPhenomD_NRTidalv2")
# jaxsiren.sirens.counterpart.JETS, JET_LOCAL_RATES and INSTRUMENTS, and
# jaxsiren.analysis.rates.DEFAULT_LOCAL_RATE (kept equal by tests/test_config.py).
JETS = ("gaussian-gw170817", "power-law-salafia2023")
JET_LOCAL_RATES = {"gaussian-gw170817": 143.9, "power-law-salafia2023": 214.8}
DEFAULT_LOCAL_RATE = 300.0
INSTRUMENTS = ("Fermi-GBM", "Swift-BAT", "SVOM-ECLAIRs", "THESEUS-XGIS")
PRIORS = ("face_on", "measured_v", "jet", "implied")
FISHERS = ("paper", "marginalised")
# Parameters of the full Fisher (jaxsiren.PARAMETER_NAMES) that may carry a nuisance prior.
NUISANCE = ("mc", "eta", "theta", "phi", "psi", "tc", "phic", "chi1", "chi2", "lambda1", "lambda2")
SKY_KNOWN = {"theta": 0.0, "phi": 0.0}
"""The default nuisance priors of fisher = "marginalised": the sky known from the
counterpart, psi, phi_c, t_c, M_c and eta free."""
SFRS = ("fiducial", "kistler", "hopkins")
METHODS = ("posterior", "gaussian", "exact")
# Paper Sec. 2.4: 8 for ET alone, 12 for ET+CE; ET-like networks 8, with CE (or 2G) 12.
DEFAULT_THRESHOLDS = {n: (12.0 if "CE" in n or n == "HLVKI+" else 8.0) for n in NETWORKS}


def _number(where: str, x, lo: float, hi: float) -> float:
    if not isinstance(x, int | float) or isinstance(x, bool) or math.isnan(x) or not (lo <= x <= hi):
        raise ValueError(f"{where} must be a number in [{lo}, {hi}], got {x!r}")
    return float(x)


@dataclasses.dataclass(frozen=True)
class DetectorSpec:
    """One entry of ``[[network.detector]]``: a named site, or a vertex and orientation.

    Angles in degrees (TOML is for people); `curve` is a shipped curve's name or the path
    of a two-column ``f[Hz] ASD`` file. Given a `site`, the other fields override it.
    """

    site: str | None = None
    name: str | None = None
    latitude: float | None = None
    longitude: float | None = None
    gamma: float | None = None
    """Arm l from local East towards North [deg]."""
    shape: str | None = None
    """"L" or "triangle"."""
    curve: str | None = None
    noise_scale: float = 1.0
    """S_n -> noise_scale^2 S_n."""

    def validate(self, where: str) -> "DetectorSpec":
        if self.site is not None and self.site not in SITES:
            raise ValueError(f"{where}.site must be one of {SITES}, got {self.site!r}")
        if self.site is None:
            missing = [
                k for k in ("latitude", "longitude", "gamma", "shape", "curve") if getattr(self, k) is None
            ]
            if missing:
                raise ValueError(f"{where}: give a site, or all of latitude, longitude, gamma, shape, curve "
                                 f"(missing {missing})")  # fmt: skip
        if self.latitude is not None:
            _number(f"{where}.latitude [deg]", self.latitude, -90.0, 90.0)
        if self.longitude is not None:
            _number(f"{where}.longitude [deg]", self.longitude, -360.0, 360.0)
        if self.gamma is not None:
            _number(f"{where}.gamma [deg]", self.gamma, -720.0, 720.0)
        if self.shape is not None and self.shape not in SHAPES:
            raise ValueError(f"{where}.shape must be one of {SHAPES}, got {self.shape!r}")
        if self.curve is not None:
            is_file = isinstance(self.curve, str) and (
                self.curve.endswith((".txt", ".csv", ".dat")) or "/" in self.curve
            )
            if not isinstance(self.curve, str) or (self.curve not in CURVES and not is_file):
                raise ValueError(f"{where}.curve must be one of {CURVES} or a file path, got {self.curve!r}")
            if is_file and not Path(self.curve).is_file():
                raise ValueError(f"{where}.curve: no noise-curve file {self.curve}")
        _number(f"{where}.noise_scale", self.noise_scale, 1e-3, 1e3)
        return self

    def to_dict(self) -> dict:
        return {k: v for k, v in dataclasses.asdict(self).items() if v is not None}


@dataclasses.dataclass(frozen=True)
class NetworkSpec:
    """A user's network: ``[network]`` with ``name``, ``f_lower`` [Hz] and ``[[network.detector]]``."""

    detector: tuple[DetectorSpec, ...]
    name: str = "custom"
    f_lower: float = 1.0

    def __post_init__(self):
        if not self.detector:
            raise ValueError("network.detector must list at least one detector")
        for i, d in enumerate(self.detector):
            d.validate(f"network.detector[{i}]")
        _number("network.f_lower [Hz]", self.f_lower, 0.1, 100.0)

    @classmethod
    def from_dict(cls, data: dict) -> "NetworkSpec":
        known = {"name", "f_lower", "detector"}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"unknown network key(s) {unknown}; known keys are {sorted(known)}")
        dets = data.get("detector", ())
        if not isinstance(dets, list | tuple):
            raise ValueError("network.detector must be a list of tables ([[network.detector]])")
        specs = []
        fields = {f.name for f in dataclasses.fields(DetectorSpec)}
        for i, d in enumerate(dets):
            bad = sorted(set(d) - fields) if isinstance(d, dict) else None
            if bad is None or bad:
                raise ValueError(
                    f"network.detector[{i}]: unknown key(s) {bad}; known keys are {sorted(fields)}"
                )
            specs.append(DetectorSpec(**d))
        return cls(detector=tuple(specs), **{k: data[k] for k in ("name", "f_lower") if k in data})

    def to_dict(self) -> dict:
        return {"name": self.name, "f_lower": self.f_lower, "detector": [d.to_dict() for d in self.detector]}


@dataclasses.dataclass(frozen=True)
class Configuration:
    """One simulated catalog and its analysis."""

    name: str
    network: "str | NetworkSpec" = "ET+CE"
    """A named network (`NETWORKS`: "ET", "ET+CE", "ET-2L", ...) or a `NetworkSpec`."""
    sigma_v: float = 0.05
    """Width of the Gaussian prior on v = cos(iota) (face_on, measured_v)."""
    prior: str = "face_on"
    """"face_on" (paper Eq. vprior), "measured_v" (Sec. 5.1), "jet" (Sec. 5.3) or "implied"
    (the inclination prior the configuration's `jet` and `instrument` imply)."""
    sigma_iota: float | None = None
    """Width of the jet profile [rad] (prior "jet"; default arccos(1 - sigma_v))."""
    sfr: str = "fiducial"
    """Star-formation rate: "fiducial", "kistler" or "hopkins" (Sec. 5.2)."""
    pop3: bool = False
    """Add the PopIII component to the fiducial SFR."""
    n_events: int = 1000
    snr_threshold: float | None = None
    """Network SNR threshold (default: 12 for ET+CE, 8 for ET)."""
    method: str = "posterior"
    """d_L error: "posterior" (truncated posterior, the paper's), "gaussian", or "exact" (the
    exact (d_L, v) posterior, a comoving-volume d_L prior; `jaxsiren.sirens.exact_posterior`)."""
    H0: float = 67.8
    """Fiducial Hubble constant [km/s/Mpc]."""
    Om: float = 0.308
    mass_mean: float = 1.33
    """Neutron-star mass mean [Msun]."""
    mass_std: float = 0.09
    z_max: float = 10.0
    seed: int = 0
    fisher: str = "paper"
    """"paper": the (d_L, v) block with every other parameter known; "marginalised": the
    full Fisher marginalised onto (d_L, v) with `nuisance_prior`."""
    nuisance_prior: dict | None = None
    """Gaussian prior widths of nuisance parameters in their units (0: known; absent:
    free), e.g. {theta = 0, phi = 0, tc = 0.01}; default for "marginalised": sky known."""
    jet: str | None = None
    """A structured-jet model (`JETS`): with `instrument`, events need a detected GRB
    too, are drawn isotropically and analysed with the prior the jet implies."""
    instrument: str | None = None
    """A gamma-ray instrument (`INSTRUMENTS`)."""
    local_rate: float | None = None
    """Local BNS merger rate [Gpc^-3 yr^-1] (rates and design only). None: the rate the
    jet preset is calibrated with (`JET_LOCAL_RATES`), or without a jet 300, the Nitz &
    Dal Canton 2021 fiducial (`effective_local_rate`)."""
    error_budget: dict | None = None
    """The ``[error_budget]`` table (`ERROR_BUDGET_KEYS`): v_pec_km_s [km/s], sigma_z,
    sigma_z0_phot, delensing, form; absent keys as `jaxsiren.ErrorBudget`'s defaults (the
    paper's budget: lensing alone)."""
    duty_cycle: float | None = None
    """Every detector's duty cycle in [0, 1], on and off independently (None: always on, the
    paper's; `jaxsiren.gw.duty_cycle`; 0.85 in the "-realistic" presets)."""
    sky_areas: bool = False
    """Give each catalog event its 90% sky area (`Catalog.omega90`; a 9x9 Fisher matrix
    per event, ~20x the paper's (d_L, v) block)."""
    spin_max: float | None = None
    """BNS aligned spins uniform in [-spin_max, spin_max] (`Population.spin_max`; None: no
    spins, the paper's). Only a waveform that reads spins sees them."""
    lambda_14: float | None = None
    """Tidal deformability of a 1.4 Msun star, Lambda(m) = lambda_14 (1.4/m)^6
    (`Population.lambda_14`; None: no tides). Only a tidal waveform sees it."""
    waveform: str | None = None
    """The waveform model (`jaxsiren.gw.approximants.WAVEFORMS`: "IMRPhenomD_NRTidalv2", ...);
    None: TaylorF2 to 2 f_LSO, the paper's."""
    implied_prior_sources: int = 16_384
    """Sources drawn to compute the prior "implied" (default:
    `jaxsiren.analysis.rates.IMPLIED_PRIOR_SOURCES`); fewer make a faster, noisier prior
    (`reproduce --fast` uses 2048)."""

    def __post_init__(self):
        def bad(field, allowed):
            return ValueError(f"{field} must be {allowed}, got {getattr(self, field)!r}")

        if not isinstance(self.name, str) or not self.name:
            raise bad("name", "a non-empty string")
        if isinstance(self.network, dict):
            object.__setattr__(self, "network", NetworkSpec.from_dict(self.network))
        if not isinstance(self.network, NetworkSpec) and self.network not in NETWORKS:
            raise bad("network", f"one of {NETWORKS} or a [network] table with [[network.detector]] entries")
        if isinstance(self.network, NetworkSpec) and self.snr_threshold is None:
            raise ValueError("snr_threshold is required with a custom network (named ones have defaults)")
        for field, allowed in (("prior", PRIORS), ("sfr", SFRS), ("method", METHODS)):
            if getattr(self, field) not in allowed:
                raise bad(field, f"one of {allowed}")
        ranges = {
            "sigma_v": (0.0, 1.0),
            "H0": (20.0, 150.0),
            "Om": (0.01, 0.99),
            "mass_mean": (0.5, 3.0),
            "mass_std": (0.0, 1.0),
            "z_max": (0.01, 20.0),
        }
        for field, (lo, hi) in ranges.items():
            x = getattr(self, field)
            if not isinstance(x, int | float) or isinstance(x, bool) or not (lo < x <= hi) or math.isnan(x):
                raise bad(field, f"a number in ({lo}, {hi}]")
        if self.sigma_iota is not None and not (0 < self.sigma_iota <= math.pi / 2):
            raise bad("sigma_iota", "a number in (0, pi/2] (rad)")
        if self.snr_threshold is not None and not (self.snr_threshold > 0):
            raise bad("snr_threshold", "> 0")
        if (
            not isinstance(self.n_events, int)
            or isinstance(self.n_events, bool)
            or not (1 <= self.n_events <= 10**6)
        ):
            raise bad("n_events", "an integer in [1, 1000000]")
        if not isinstance(self.seed, int) or isinstance(self.seed, bool) or self.seed < 0:
            raise bad("seed", "a non-negative integer")
        if not isinstance(self.pop3, bool):
            raise bad("pop3", "true or false")
        if self.fisher not in FISHERS:
            raise bad("fisher", f"one of {FISHERS}")
        if self.nuisance_prior is not None:
            if self.fisher != "marginalised":
                raise ValueError('nuisance_prior needs fisher = "marginalised"')
            if not isinstance(self.nuisance_prior, dict):
                raise bad("nuisance_prior", "a table of parameter = width")
            for k, w in self.nuisance_prior.items():
                if k not in NUISANCE:
                    raise ValueError(f"nuisance_prior.{k}: not a nuisance parameter; they are {NUISANCE}")
                if not isinstance(w, int | float) or isinstance(w, bool) or not w >= 0:
                    raise ValueError(
                        f"nuisance_prior.{k} must be a width >= 0 (0: known; inf: free), got {w!r}"
                    )
        if (self.jet is None) != (self.instrument is None):
            raise ValueError("jet and instrument go together: give both or neither")
        if self.prior == "implied" and self.jet is None:
            raise ValueError('prior "implied" needs a jet and an instrument')
        if self.jet is not None and self.jet not in JETS:
            raise bad("jet", f"one of {JETS}")
        if self.instrument is not None and self.instrument not in INSTRUMENTS:
            raise bad("instrument", f"one of {INSTRUMENTS}")
        if self.local_rate is not None and (
            not isinstance(self.local_rate, int | float)
            or isinstance(self.local_rate, bool)
            or not (0 < self.local_rate <= 1e5)
        ):
            raise bad("local_rate", "a number in (0, 100000] [Gpc^-3 yr^-1]")
        if self.error_budget is not None:
            _check_error_budget(self.error_budget)
        if self.duty_cycle is not None:
            _number("duty_cycle", self.duty_cycle, 0.0, 1.0)
        if not isinstance(self.sky_areas, bool):
            raise bad("sky_areas", "true or false")
        if self.spin_max is not None:
            _number("spin_max", self.spin_max, 0.0, 1.0)
        if self.lambda_14 is not None:
            _number("lambda_14", self.lambda_14, 0.0, 5000.0)
        if self.waveform is not None and self.waveform not in WAVEFORMS:
            raise bad("waveform", f"one of {sorted(WAVEFORMS)}")
        n = self.implied_prior_sources
        if not isinstance(n, int) or isinstance(n, bool) or not (256 <= n <= 10**7):
            raise bad("implied_prior_sources", "an integer in [256, 10000000]")

    @property
    def effective_local_rate(self) -> float:
        """R0 [Gpc^-3 yr^-1]: `local_rate`, else the jet preset's calibrated one, else 300."""
        if self.local_rate is not None:
            return float(self.local_rate)
        return JET_LOCAL_RATES[self.jet] if self.jet is not None else DEFAULT_LOCAL_RATE

    @property
    def threshold(self) -> float:
        return self.snr_threshold if self.snr_threshold is not None else DEFAULT_THRESHOLDS[self.network_name]

    @property
    def nuisance_widths(self) -> dict | None:
        """The nuisance priors of the catalog's Fisher (None: the paper's (d_L, v) block)."""
        if self.fisher == "paper":
            return None
        return dict(SKY_KNOWN if self.nuisance_prior is None else self.nuisance_prior)

    @property
    def jet_width(self) -> float:
        """sigma_iota [rad]: as given, else arccos(1 - sigma_v) (paper Sec. 5.3)."""
        return self.sigma_iota if self.sigma_iota is not None else math.acos(1.0 - self.sigma_v)

    def replace(self, **changes) -> "Configuration":
        return dataclasses.replace(self, **changes)

    @classmethod
    def from_dict(cls, data: dict) -> "Configuration":
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"unknown configuration key(s) {unknown}; known keys are {sorted(known)}")
        return cls(**data)

    @property
    def network_name(self) -> str:
        return self.network.name if isinstance(self.network, NetworkSpec) else self.network

    def to_dict(self) -> dict:
        out = {k: getattr(self, k) for k in (f.name for f in dataclasses.fields(self))}
        if isinstance(self.network, NetworkSpec):
            out["network"] = self.network.to_dict()
        return {k: v for k, v in out.items() if v is not None}

    def to_toml(self) -> str:
        lines, tables = [], []
        for k, v in self.to_dict().items():
            if isinstance(v, dict) and k in ("nuisance_prior", "error_budget"):
                tables.append(f"\n[{k}]")
                tables += [f"{kk} = {_toml_value(vv)}" for kk, vv in v.items()]
                continue
            if isinstance(v, dict):  # the [network] table goes last
                tables.append("\n[network]")
                tables += [f"{kk} = {_toml_value(vv)}" for kk, vv in v.items() if kk != "detector"]
                for d in v["detector"]:
                    tables.append("\n[[network.detector]]")
                    tables += [f"{kk} = {_toml_value(vv)}" for kk, vv in d.items()]
                continue
            lines.append(f"{k} = {_toml_value(v)}")
        return "\n".join(lines + tables) + "\n"


ERROR_BUDGET_KEYS = {
    "v_pec_km_s": (0.0, 10_000.0),
    "sigma_z": (0.0, 1.0),
    "sigma_z0_phot": (0.0, 1.0),
    "delensing": (0.0, 1.0),
}
"""Numeric keys of ``[error_budget]`` and their ranges (`jaxsiren.ErrorBudget`'s fields)."""
PECULIAR_VELOCITY_FORMS = ("hui-greene", "kocsis")
FULL_BUDGET = {"v_pec_km_s": 500.0, "sigma_z": 1e-4}
"""The realistic budget of the "-full-budget" presets (`jaxsiren.ErrorBudget.full`)."""


def _check_error_budget(table) -> None:
    if not isinstance(table, dict):
        raise ValueError("error_budget must be a table of key = value ([error_budget])")
    known = {*ERROR_BUDGET_KEYS, "form"}
    unknown = sorted(set(table) - known)
    if unknown:
        raise ValueError(f"unknown error_budget key(s) {unknown}; known keys are {sorted(known)}")
    for k, (lo, hi) in ERROR_BUDGET_KEYS.items():
        if k in table:
            _number(f"error_budget.{k}", table[k], lo, hi)
    if "form" in table and table["form"] not in PECULIAR_VELOCITY_FORMS:
        raise ValueError(f"error_budget.form must be one of {PECULIAR_VELOCITY_FORMS}, got {table['form']!r}")


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float) and math.isinf(v):
        return "inf" if v > 0 else "-inf"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    return repr(v)


def load_configuration(path: str | Path) -> Configuration:
    """Read a TOML file of `Configuration` keys; errors name the file."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ValueError(f"cannot read configuration {path}: {exc}") from None
    data.setdefault("name", path.stem)
    try:
        return Configuration.from_dict(data)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{path}: {exc}") from None


_PAPER = {
    "A": Configuration("A", network="ET+CE", sigma_v=0.05),
    "B": Configuration("B", network="ET+CE", sigma_v=0.003),
    "C": Configuration("C", network="ET", sigma_v=0.05),
    "D": Configuration("D", network="ET", sigma_v=0.003),
}
PRESETS = dict(_PAPER)
for _k, _c in _PAPER.items():
    PRESETS[f"{_k}-measured"] = _c.replace(name=f"{_k}-measured", prior="measured_v")
for _k in ("B", "D"):
    PRESETS[f"{_k}-jet"] = _PAPER[_k].replace(name=f"{_k}-jet", prior="jet")
for _s in ("kistler", "hopkins"):
    PRESETS[f"B-{_s}"] = _PAPER["B"].replace(name=f"B-{_s}", sfr=_s)
for _k in _PAPER:
    PRESETS[f"{_k}-marginalised"] = _PAPER[_k].replace(name=f"{_k}-marginalised", fisher="marginalised")
# Counterparts as physics (issue 11): the GRB must be detected; the v prior is the jet's.
for _k, _j, _i in (
    ("B", "power-law-salafia2023", "Fermi-GBM"),
    ("B", "gaussian-gw170817", "Fermi-GBM"),
    ("B", "power-law-salafia2023", "THESEUS-XGIS"),
    ("D", "power-law-salafia2023", "Fermi-GBM"),
):
    _tag = {"Fermi-GBM": "gbm", "THESEUS-XGIS": "theseus"}[_i]
    _name = f"{_k}-jet-{_tag}" if _j.startswith("power") else f"{_k}-gaussian-jet-{_tag}"
    PRESETS[_name] = _PAPER[_k].replace(name=_name, jet=_j, instrument=_i, prior="implied")
# The paper's configurations with a realistic error budget (host peculiar velocities and
# spectroscopic redshifts besides lensing).
for _k in _PAPER:
    PRESETS[f"{_k}-full-budget"] = _PAPER[_k].replace(
        name=f"{_k}-full-budget", error_budget=dict(FULL_BUDGET)
    )
# And with every detector observing 85% of the time, independently (GWFAST's and the ET
# design study's assumption).
REALISTIC_DUTY_CYCLE = 0.85
for _k in _PAPER:
    PRESETS[f"{_k}-realistic"] = PRESETS[f"{_k}-full-budget"].replace(
        name=f"{_k}-realistic", duty_cycle=REALISTIC_DUTY_CYCLE
    )


def preset(name: str) -> Configuration:
    """A named configuration: A, B, C, D, X-measured, B-jet, D-jet, B-kistler, B-hopkins,
    X-marginalised, B-jet-gbm, B-gaussian-jet-gbm, B-jet-theseus, D-jet-gbm, X-full-budget,
    X-realistic (the full budget and 85% duty cycles)."""
    if name not in PRESETS:
        raise ValueError(f"unknown configuration {name!r}; presets are {sorted(PRESETS)}")
    return PRESETS[name]
