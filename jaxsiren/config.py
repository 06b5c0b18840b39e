"""Configurations of a study: frozen, validated dataclasses read from and written to TOML.

No JAX and no physics here: `jaxsiren.pipeline` turns a `Configuration` into networks,
priors and populations. The paper's presets are A-D (paper Sec. 2.4) and the variants of
its Sec. 5.
"""

import dataclasses
import math
import tomllib
from pathlib import Path

NETWORKS = ("ET", "ET+CE")
PRIORS = ("face_on", "measured_v", "jet")
SFRS = ("fiducial", "kistler", "hopkins")
METHODS = ("posterior", "gaussian")
DEFAULT_THRESHOLDS = {"ET+CE": 12.0, "ET": 8.0}  # paper Sec. 2.4


@dataclasses.dataclass(frozen=True)
class Configuration:
    """One simulated catalog and its analysis."""

    name: str
    network: str = "ET+CE"
    """"ET" (3 interferometers) or "ET+CE" (5)."""
    sigma_v: float = 0.05
    """Width of the Gaussian prior on v = cos(iota) (face_on, measured_v)."""
    prior: str = "face_on"
    """"face_on" (paper Eq. vprior), "measured_v" (Sec. 5.1) or "jet" (Sec. 5.3)."""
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
    """d_L error: "posterior" (truncated posterior, the paper's) or "gaussian"."""
    H0: float = 67.8
    """Fiducial Hubble constant [km/s/Mpc]."""
    Om: float = 0.308
    mass_mean: float = 1.33
    """Neutron-star mass mean [Msun]."""
    mass_std: float = 0.09
    z_max: float = 10.0
    seed: int = 0

    def __post_init__(self):
        def bad(field, allowed):
            return ValueError(f"{field} must be {allowed}, got {getattr(self, field)!r}")

        if not isinstance(self.name, str) or not self.name:
            raise bad("name", "a non-empty string")
        for field, allowed in (("network", NETWORKS), ("prior", PRIORS), ("sfr", SFRS), ("method", METHODS)):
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

    @property
    def threshold(self) -> float:
        return self.snr_threshold if self.snr_threshold is not None else DEFAULT_THRESHOLDS[self.network]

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

    def to_dict(self) -> dict:
        return {k: v for k, v in dataclasses.asdict(self).items() if v is not None}

    def to_toml(self) -> str:
        lines = []
        for k, v in self.to_dict().items():
            if isinstance(v, bool):
                lines.append(f"{k} = {'true' if v else 'false'}")
            elif isinstance(v, str):
                lines.append(f'{k} = "{v}"')
            else:
                lines.append(f"{k} = {v!r}")
        return "\n".join(lines) + "\n"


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


def preset(name: str) -> Configuration:
    """A named configuration: A, B, C, D, X-measured, B-jet, D-jet, B-kistler, B-hopkins."""
    if name not in PRESETS:
        raise ValueError(f"unknown configuration {name!r}; presets are {sorted(PRESETS)}")
    return PRESETS[name]
