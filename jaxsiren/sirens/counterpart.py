"""The short-GRB counterpart as physics: structured jets, gamma-ray instruments, and the
probability that a source's prompt emission triggers an instrument.

A jet's isotropic-equivalent peak luminosity falls with the viewing angle theta_v
(the inclination folded onto [0, pi/2]): L(theta_v) = L_c l(theta_v). A source at
redshift z and luminosity distance d_L then has peak flux

    P = L / (4 pi d_L^2) * int_{E1 (1+z)}^{E2 (1+z)} N(E) dE / int_{1 keV}^{10 MeV} E N(E) dE

in the instrument band [E1, E2] (photons cm^-2 s^-1; with E N(E) in the numerator it is
an energy flux, erg cm^-2 s^-1). N(E) is the rest-frame photon spectrum, a cut-off power
law with peak energy E_p. The detection probability is that of P above the instrument's
threshold, times its sky fraction and duty cycle; it is smooth (a normal CDF in ln P, or
the jet's luminosity function), so it joins the design gradients as the GW selection does.

Every preset names its source. Where the sources we could read give no number, the
value is marked as our assumption; see the research note ``counterparts_and_sites.md``.
"""

import math

import equinox as eqx
import jax.numpy as jnp
from jax.scipy.special import erfc
from jaxtyping import Array, ArrayLike, Float

from jaxsiren._checks import check_range
from jaxsiren._chunks import as_input, as_traced
from jaxsiren._compile import jit, jit_when_concrete
from jaxsiren._quadrature import gauss_legendre

KEV_ERG = 1.602176634e-9
"""1 keV in erg."""
MPC_CM = 3.0856775814913673e24
"""1 Mpc in cm."""
BOLOMETRIC_KEV = (1.0, 1.0e4)
"""Rest-frame band [keV] in which jet luminosities are quoted (1 keV - 10 MeV)."""
_N_ENERGY_NODES = 48
TRIGGER_TIMESCALE_S = 0.064
"""Timescale [s] of the jets' peak luminosities and of a short burst's trigger (`Instrument`)."""


class Jet(eqx.Module):
    """A structured jet: its profile l(theta_v), core luminosity and spectrum.

    `profile` "gaussian": l = exp(-theta_v^2 / (2 theta_c^2)); "power_law": l = 1 inside
    theta_c and (theta_v/theta_c)^(-alpha_l) outside (Salafia et al. 2023). `lf_slope`
    None: every jet has core luminosity `l_core`; a number A: l_core is the lower end of
    a power-law luminosity function p(L_c) ~ L_c^(-A), L_c >= l_core.
    """

    profile: str = eqx.field(static=True)
    theta_c: Float[ArrayLike, ""]
    """Core angle [rad]."""
    l_core: Float[ArrayLike, ""]
    """Core (on-axis) isotropic-equivalent peak luminosity [erg/s], 1 keV - 10 MeV rest frame."""
    alpha_l: Float[ArrayLike, ""] = 4.7
    """Power-law wing slope (profile "power_law")."""
    lf_slope: Float[ArrayLike, ""] | None = None
    """Slope A of the luminosity function above `l_core`; None: one luminosity for all jets."""
    e_peak_kev: Float[ArrayLike, ""] = 1000.0
    """Rest-frame peak energy of E^2 N(E) on the jet axis [keV]."""
    e_peak_slope: Float[ArrayLike, ""] = 0.0
    """E_p(theta_v) = e_peak_kev * l(theta_v)^e_peak_slope (off-axis softening)."""
    alpha_spec: Float[ArrayLike, ""] = -0.6
    """Low-energy photon index of the cut-off power law N(E) ~ E^alpha exp(-(2+alpha) E/E_p)."""

    def __check_init__(self):
        if self.profile not in ("gaussian", "power_law"):
            raise ValueError(f"profile must be 'gaussian' or 'power_law', got {self.profile!r}")
        check_range("theta_c [rad]", self.theta_c, 0.0, jnp.pi / 2, lo_open=True)
        check_range("l_core [erg/s]", self.l_core, 0.0, jnp.inf, lo_open=True, hi_open=True)
        check_range("alpha_l", self.alpha_l, 0.0, jnp.inf, lo_open=True, hi_open=True)
        if self.lf_slope is not None:
            check_range("lf_slope", self.lf_slope, 1.0, jnp.inf, lo_open=True, hi_open=True)
        check_range("e_peak_kev [keV]", self.e_peak_kev, 0.0, jnp.inf, lo_open=True, hi_open=True)
        # E_p softens off axis (slope >= 0); 2 is far past any published E_p-L slope (~0.4-0.6).
        check_range("e_peak_slope", self.e_peak_slope, 0.0, 2.0)
        check_range("alpha_spec", self.alpha_spec, -2.0, 1.0, lo_open=True)


@jit_when_concrete
def viewing_angle(v: Float[ArrayLike, "*n"]) -> Float[Array, "*n"]:
    """theta_v [rad] in [0, pi/2] of a source with v = cos(iota) (face-off folded onto face-on).

    The square root's derivative is infinite at |v| = 1; the double where keeps it out
    of gradients there (theta_v has zero weight exactly on axis in every integral here).
    """
    a = jnp.abs(jnp.asarray(v, dtype=float))
    inside = a < 1.0
    return jnp.where(inside, jnp.arccos(jnp.where(inside, a, 0.0)), 0.0)


@jit_when_concrete
def log_profile(jet: Jet, theta_v: Float[ArrayLike, "*n"]) -> Float[Array, "*n"]:
    """ln l(theta_v) of `jet` (in logs: far off axis l underflows, its logarithm does not)."""
    x = jnp.asarray(theta_v) / jet.theta_c
    if jet.profile == "gaussian":
        return -0.5 * x**2
    # Continuous at the core edge (a kink, not a jump): both branches are 0 there.
    return -jet.alpha_l * jnp.log(jnp.maximum(x, 1.0))


@jit_when_concrete
def profile(jet: Jet, theta_v: Float[ArrayLike, "*n"]) -> Float[Array, "*n"]:
    """l(theta_v) = L(theta_v)/L_c of `jet`."""
    return jnp.exp(log_profile(jet, theta_v))


class Instrument(eqx.Module):
    """A gamma-ray monitor: trigger band, threshold and timescale, field of view, duty cycle,
    its own localisation and the X-ray follow-up that refines it.

    All fields are static (structure, not knobs): an instrument in a `Design` is part of
    the compiled program, and `jax.grad` over a design sees no leaves here.

    Trigger timescale. Jet luminosities here are peak luminosities on 64 ms, the timescale
    on which short bursts are usually found (GRB 170817A's L_iso is its 64 ms peak,
    Goldstein et al. 2017). A threshold quoted on another window dt is brought to 64 ms by
    the background-limited law F_th ~ dt^(-1/2) (signal ~ dt, noise ~ sqrt(dt)): our
    assumption, exact for a burst whose peak lasts longer than both windows
    (`threshold_64ms`).
    """

    name: str = eqx.field(static=True)
    band_kev: tuple[float, float] = eqx.field(static=True)
    threshold: float = eqx.field(static=True)
    """Peak-flux threshold on `timescale_s`: ph cm^-2 s^-1 (`flux` "photon") or erg cm^-2 s^-1 ("energy")."""
    flux: str = eqx.field(static=True)
    sky_fraction: float = eqx.field(static=True)
    """Field of view / 4 pi."""
    duty_cycle: float = eqx.field(static=True)
    source: str = eqx.field(static=True)
    """Where each number comes from ([A] abstract, [C] code, assumption), as in the research note."""
    timescale_s: float = eqx.field(static=True, default=TRIGGER_TIMESCALE_S)
    """Accumulation window [s] on which `threshold` is quoted, in (0, 10]."""
    localisation_deg2: float = eqx.field(static=True, default=float("inf"))
    """Area [deg^2] of the instrument's own 90% localisation of a short burst (inf: none)."""
    xray_followup: float = eqx.field(static=True, default=0.0)
    """Probability that the mission's X-ray telescope localises the afterglow to arcseconds."""

    def __check_init__(self):
        lo, hi = self.band_kev
        if not 0 < lo < hi:
            raise ValueError(f"band_kev must be (E1, E2) with 0 < E1 < E2 [keV], got {self.band_kev}")
        if self.flux not in ("photon", "energy"):
            raise ValueError(f"flux must be 'photon' or 'energy', got {self.flux!r}")
        if not (self.threshold > 0 and math.isfinite(self.threshold)):
            raise ValueError(f"threshold must be finite and > 0, got {self.threshold}")
        for field in ("sky_fraction", "duty_cycle"):
            if not 0 < getattr(self, field) <= 1:
                raise ValueError(f"{field} must be in (0, 1], got {getattr(self, field)}")
        if not 0 < self.timescale_s <= 10:
            raise ValueError(f"timescale_s must be in (0, 10] [s], got {self.timescale_s}")
        if not self.localisation_deg2 > 0:
            raise ValueError(
                f"localisation_deg2 must be > 0 [deg^2] (inf: none), got {self.localisation_deg2}"
            )
        if not 0 <= self.xray_followup <= 1:
            raise ValueError(f"xray_followup must be in [0, 1], got {self.xray_followup}")

    @property
    def efficiency(self) -> float:
        """Sky fraction times duty cycle: the chance a burst falls in view while observing."""
        return self.sky_fraction * self.duty_cycle

    @property
    def threshold_64ms(self) -> float:
        """`threshold` brought to the jets' 64 ms peak fluxes (class docstring)."""
        return self.threshold * math.sqrt(self.timescale_s / TRIGGER_TIMESCALE_S)


def _circle_deg2(radius_deg: float) -> float:
    return math.pi * radius_deg**2


INSTRUMENTS = {
    "Fermi-GBM": Instrument(
        "Fermi-GBM", (10.0, 1000.0), 2.28, "photon", 0.70, 0.85,
        "2.28 ph/cm2/s in 10-1000 keV on 64 ms: GWToolbox HE_detectors.py [C] (short bursts "
        "trigger on 16 ms-8 s windows, Meegan et al. 2009, ApJ 702, 791 [A]); 8.8 sr "
        "unocculted sky (gcn.nasa.gov) [A]; duty cycle 0.85 for SAA passages: our assumption "
        "(no number found); 90% localisation: a 5 deg statistical radius (our assumption for "
        "a short burst) and the 3.7 deg systematic of Connaughton et al. 2015 (ApJS 216, 32) "
        "in quadrature, a 2-d Gaussian's 90% circle; no X-ray telescope",
        timescale_s=0.064, localisation_deg2=_circle_deg2(2.146 * math.hypot(5.0, 3.7)),
    ),
    "Swift-BAT": Instrument(
        "Swift-BAT", (15.0, 150.0), 1.5, "photon", 0.11, 0.90,
        "15-150 keV: Barthelmy et al. 2005 (SSRv 120, 143) [A]; 1.5 ph/cm2/s on 20 ms "
        "(short-burst trigger): GWToolbox HE_detectors.py [C]; 1.4 sr half-coded [A]; duty "
        "cycle 0.90: our assumption; 1-4 arcmin localisation (3 arcmin radius used) [A]; "
        "XRT localises 60% of Swift short bursts well enough for a host search (Fong et al. "
        "2022, ApJ 940, 56: 90 of the Swift short GRBs of 2005-2021, ~60%) [A]",
        timescale_s=0.020, localisation_deg2=_circle_deg2(3.0 / 60.0), xray_followup=0.6,
    ),
    "SVOM-ECLAIRs": Instrument(
        "SVOM-ECLAIRs", (4.0, 250.0), 2.0e-8, "energy", 0.16, 0.90,
        "4-250 keV and 2e-8 erg/cm2/s: GWToolbox HE_detectors.py [C] (timescale not given: "
        "64 ms assumed); 2 sr [A]; duty cycle 0.90: our assumption; 12 arcmin ECLAIRs "
        "localisation, MXT follow-up to < 2 arcmin (CNES) [A]; MXT afterglow fraction 0.6 as "
        "Swift-XRT's: our assumption",
        localisation_deg2=_circle_deg2(12.0 / 60.0), xray_followup=0.6,
    ),
    "THESEUS-XGIS": Instrument(
        "THESEUS-XGIS", (2.0, 150.0), 1.0e-8, "energy", 0.16, 0.90,
        "2-150 keV imaging band and 2 sr: Labanti et al. 2021 [A]; threshold 1e-8 erg/cm2/s "
        "on 64 ms and duty cycle 0.90: our assumptions (no published threshold found); "
        "< 15 arcmin localisation (Mereghetti et al. 2021) [A]; SXI afterglow fraction 0.6 as "
        "Swift-XRT's: our assumption",
        localisation_deg2=_circle_deg2(15.0 / 60.0), xray_followup=0.6,
    ),
}  # fmt: skip
"""Instruments by name; each `source` says which numbers are published and which assumed."""


GW170817_VIEW_DEG = 20.0
"""Viewing angle of GW170817 [deg] (Mooley et al. 2018: 20 +- 5)."""
GRB170817A_L_ISO = 1.6e47
"""Isotropic-equivalent peak luminosity of GRB 170817A [erg/s] (Goldstein et al. 2017, ApJL 848, L14)."""
GRB170817A_E_PEAK_KEV = 185.0
"""Peak energy of GRB 170817A's main pulse [keV] (Goldstein et al. 2017; z = 0.0098 ignored)."""


JETS = {
    # Both calibrated by `jaxsiren rates --calibrate` (`jaxsiren.analysis.calibration`):
    # GRB 170817A's L_iso and E_p at 20 deg and the short-GRB rates of Fermi-GBM and
    # Swift-BAT (80% of them from BNS mergers), fitted jointly with R0 (`JET_LOCAL_RATES`)
    # under each family's published priors. Values rounded to 4 digits; their fit errors
    # are in REPORT.md and benchmarks/README.md.
    # Gaussian jet of GW170817: theta_c prior 4.7 +- 1.1 deg (Howell et al. 2019, as the
    # paper quotes); E_p(theta_v) = E_p,c l^s.
    "gaussian-gw170817": lambda: Jet("gaussian", 0.07901, 2.777e51, e_peak_kev=1327.0, e_peak_slope=0.2008),
    # Quasi-universal power-law jet of Salafia, Ravasio, Ghirlanda & Mandel 2023
    # (arXiv:2306.15488) [A]: priors theta_c = 2.1 deg, alpha_L = 4.7, p(L_c) ~ L_c^-3.2
    # above 5e51 erg/s, E_p ~ L^0.4 (applied along the profile: our reading).
    "power-law-salafia2023": lambda: Jet(
        "power_law",
        0.03814,
        5.151e51,
        alpha_l=4.820,
        lf_slope=3.192,
        e_peak_kev=1409.0,
        e_peak_slope=0.1946,
    ),
}
"""Jet models by name (functions, so each call gives a fresh pytree)."""


JET_LOCAL_RATES = {"gaussian-gw170817": 143.9, "power-law-salafia2023": 214.8}
"""Local BNS rate R0 [Gpc^-3 yr^-1] each jet preset is calibrated with (`JETS`)."""


def jet(name: str) -> Jet:
    """A jet model by name (`JETS`)."""
    if name not in JETS:
        raise ValueError(f"unknown jet {name!r}; jets are {sorted(JETS)}")
    return JETS[name]()


def instrument(name: str) -> Instrument:
    """A gamma-ray instrument by name (`INSTRUMENTS`)."""
    if name not in INSTRUMENTS:
        raise ValueError(f"unknown instrument {name!r}; instruments are {sorted(INSTRUMENTS)}")
    return INSTRUMENTS[name]


def _log_band_integral(jet, lo_kev, hi_kev, e_peak_kev, moment):
    """ln int E^moment N(E) dE over [lo, hi] (Gauss-Legendre in ln E, summed in logs so a
    spectrum far softer than the band gives a large negative number, not log(0)).

    The band (shape a) and E_peak (shape b) broadcast only in the sum: the nodes, their
    weights and powers are computed on the band's own shape, so a grid of sources x
    inclinations costs one multiply-add and one exponential per (pair, node)."""
    u, w = gauss_legendre(jnp.log(lo_kev), jnp.log(hi_kev), _N_ENERGY_NODES)
    # ln[E^moment N(E) E] with N(E) = E^alpha exp(-(2 + alpha) E/E_p) (dE = E du), written
    # as (per node) - E * (per E_peak).
    per_node = jnp.log(w) + (moment + 1.0 + jet.alpha_spec) * u
    energy = jnp.exp(u)
    softness = (2.0 + jet.alpha_spec) / jnp.asarray(e_peak_kev)[..., None]
    # The sum in logs, relative to the lowest-energy node's term (the nodes ascend): as
    # E_k > E_0 and the softness is > 0, every term is at most (w_k/w_0)(E_k/E_0)^(moment +
    # 1 + alpha) times it, so the sum lies between 1 and a constant of the band (< 1e15 in
    # 1 keV-10 MeV) and neither overflows nor underflows, which is what logsumexp's max
    # guards against. The terms are added one node at a time, one elementwise loop over
    # the grid, where XLA's reduction of a short trailing axis made two passes: a
    # joint-rate block's flux costs ~55 instead of 220 ms; the two agree to 1.8e-15
    # relative (z < 10, E_p 1e-3-1e5 keV).
    s = softness[..., 0]
    lead = per_node[..., 0] - energy[..., 0] * s
    total = 0.0
    for k in range(1, _N_ENERGY_NODES):
        total = total + jnp.exp((per_node[..., k] - per_node[..., 0]) - (energy[..., k] - energy[..., 0]) * s)
    return lead + jnp.log1p(total)


def log_band_fraction(jet: Jet, inst: Instrument, z, log_e_peak_kev):
    """ln of the observed band flux per unit bolometric energy flux (photons/erg or 1)."""
    # One compiled program per (jet, instrument) kind and shapes; their floats are inputs.
    return _log_band_fraction(*as_traced((jet, inst)), as_input(z), as_input(log_e_peak_kev))


@jit
def _log_band_fraction(jet, inst, z, log_e_peak_kev):
    log_ep = jnp.asarray(log_e_peak_kev, dtype=float)
    z = jnp.asarray(z, dtype=float)
    lo, hi = inst.band_kev
    moment = 0.0 if inst.flux == "photon" else 1.0
    # The band's nodes on z's shape, E_peak on its own: broadcast inside the sum (a
    # joint-rate block is 2,048 sources x 513 inclinations, with 48 nodes each).
    num = _log_band_integral(jet, lo * (1.0 + z), hi * (1.0 + z), jnp.exp(log_ep), moment)
    # The bolometric integral depends on E_peak alone: on E_peak's own shape.
    ep = jnp.exp(log_ep)
    den = _log_band_integral(jet, *(jnp.full_like(ep, b) for b in BOLOMETRIC_KEV), ep, 1.0)
    # Rest-frame keV -> erg in the bolometric energy; photon counts carry 1/KEV_ERG.
    return num - den - (jnp.log(KEV_ERG) if inst.flux == "photon" else 0.0)


def band_fraction(jet: Jet, inst: Instrument, z, e_peak_kev):
    """Observed band flux per unit bolometric energy flux: photons/erg ("photon") or 1 ("energy")."""
    return jnp.exp(log_band_fraction(jet, inst, z, jnp.log(jnp.asarray(e_peak_kev, dtype=float))))


@jit_when_concrete
def log_peak_flux_per_core_luminosity(jet: Jet, inst: Instrument, z, dl_mpc, v):
    """ln of `peak_flux_per_core_luminosity` (finite however far off axis)."""
    log_l = log_profile(jet, viewing_angle(v))
    log_ep = jnp.log(jet.e_peak_kev) + jet.e_peak_slope * log_l
    log_area = jnp.log(4.0 * jnp.pi) + 2.0 * (jnp.log(jnp.asarray(dl_mpc)) + jnp.log(MPC_CM))
    return log_l - log_area + log_band_fraction(jet, inst, z, log_ep)


@jit_when_concrete
def peak_flux_per_core_luminosity(jet: Jet, inst: Instrument, z, dl_mpc, v):
    """Peak flux in `inst`'s band and units for a core luminosity of 1 erg/s.

    Times L_c [erg/s] it is the source's peak flux. z may be traced (design gradients),
    as may d_L [Mpc] and v.
    """
    return jnp.exp(log_peak_flux_per_core_luminosity(jet, inst, z, dl_mpc, v))


DEFAULT_FLUX_TAU = 0.1
"""Width in ln(peak flux) of the smooth trigger threshold of a one-luminosity jet (tau -> 0:
the hard cut). 0.1 is a 10% flux uncertainty at threshold, well inside the factor-of-2
spread of instruments' quoted thresholds."""


def detection_probability(
    jet: Jet, inst: Instrument, z, dl_mpc, v, *, tau=DEFAULT_FLUX_TAU, in_view: bool = True
) -> Float[Array, "*n"]:
    """Probability that the prompt emission of a source at (z, d_L [Mpc], v) triggers `inst`.

    One-luminosity jets: Phi(ln(P/P_th)/tau), the smooth counterpart of P > P_th (tau -> 0
    is the cut; tau must be > 0). Jets with a luminosity function: P(L_c > L_needed) =
    min(1, (L_needed/l_core)^(1 - A)), continuous in every input. `in_view` multiplies by
    the instrument's sky fraction times duty cycle.
    """
    jet, inst, tau = as_traced((jet, inst, tau))
    return _detection_probability(jet, inst, *(as_input(x) for x in (z, dl_mpc, v)), tau, in_view)


@jit
def _detection_probability(jet, inst, z, dl_mpc, v, tau, in_view):
    # ln of the core luminosity needed to reach threshold, relative to l_core.
    ln_ratio = (
        jnp.log(inst.threshold_64ms)
        - log_peak_flux_per_core_luminosity(jet, inst, z, dl_mpc, v)
        - jnp.log(jet.l_core)
    )
    if jet.lf_slope is None:
        # Phi(-r/tau) as erfc(r/(tau sqrt 2))/2: one erfc, accurate in both tails. (norm.cdf
        # computes erf and two erfc under selects, and fused with the flux above that kept
        # XLA from vectorising the loop: a joint-rate block's P_GRB took 190 against 55 ms.)
        p = 0.5 * erfc(ln_ratio / (tau * math.sqrt(2.0)))
    else:
        p = jnp.exp((1.0 - jet.lf_slope) * jnp.maximum(ln_ratio, 0.0))
    return p * (inst.efficiency if in_view else 1.0)


__all__ = [
    "INSTRUMENTS",
    "JETS",
    "JET_LOCAL_RATES",
    "Instrument",
    "Jet",
    "band_fraction",
    "detection_probability",
    "instrument",
    "jet",
    "peak_flux_per_core_luminosity",
    "profile",
    "viewing_angle",
]
