r"""Interferometer geometry on the rotating Earth and antenna patterns (paper section 2.1).

Frame: the paper's geocentric frame, z along the Earth's rotation axis; at t = 0 the
Earth-fixed and inertial axes coincide, and a detector at east longitude $\lambda_0$ sits at
$\lambda(t) = \lambda_0 + \Omega t$ (a spherical Earth of radius R, rate $\Omega$; constants).

A detector has arms $\hat l$ at angle $\gamma$ north of east and $\hat m$ at $\gamma + \zeta$;
its tensor is $D = (\hat l \hat l - \hat m \hat m)/2$.

Polarization convention (the paper leaves it open; we fix it here). For a source in the
direction $\hat n(\theta, \phi)$ (pointing *to* the source) with spherical unit vectors
$\hat e_\theta, \hat e_\phi$ there,
$\hat X = \cos\psi\, \hat e_\phi + \sin\psi\, \hat e_\theta$ and $\hat Y = -\hat n \times \hat X$
(the paper's construction), $e^+ = XX - YY$, $e^\times = XY + YX$, $F^{+,\times} = D : e^{+,\times}$.
With this choice $\psi \to \psi + \pi/2$ flips the sign of both patterns and
$\psi \to \psi + \pi$ leaves them unchanged.
"""

import dataclasses
import math

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from jaxsiren._checks import check_range
from jaxsiren._compile import jit_when_concrete
from jaxsiren.constants import OMEGA_EARTH_RAD_S, R_EARTH_S
from jaxsiren.gw.psd import NoiseCurve, noise_curve


class Detector(eqx.Module):
    """One interferometer: site, arm orientation, opening angle and noise curve (paper Table 1)."""

    name: str = eqx.field(static=True)
    longitude: float
    """East longitude lambda_0 [rad] at t = 0."""
    latitude: float
    """North latitude [rad]."""
    gamma: float
    """Angle of arm l, counted from east towards north [rad]."""
    zeta: float
    """Opening angle between the arms [rad] (pi/2 for L-shaped, pi/3 for ET)."""
    noise: NoiseCurve
    noise_scale: float = 1.0
    """Amplitude scale a of the noise: S_n -> a^2 S_n (a design knob; 1 is the curve as shipped)."""
    duty_cycle: float | None = None
    """Fraction of the time the detector observes, independently of the others, in [0, 1]
    (a leaf: `jaxsiren.gw.duty_cycle`); None: always on, the paper's assumption."""

    def __check_init__(self):
        if self.duty_cycle is not None:
            check_range(f"duty_cycle of {self.name}", self.duty_cycle, 0.0, 1.0)


def _site_basis(det: Detector, t: Float[ArrayLike, "*t"]):
    """Unit vectors (e_r, e_E, e_N) at the detector's site at time t [s], each (*t, 3)."""
    lam = det.longitude + OMEGA_EARTH_RAD_S * jnp.asarray(t)
    cl, sl = jnp.cos(lam), jnp.sin(lam)
    cb, sb = jnp.cos(det.latitude), jnp.sin(det.latitude)
    zero = jnp.zeros_like(cl)
    e_r = jnp.stack([cb * cl, cb * sl, sb + zero], axis=-1)
    e_e = jnp.stack([-sl, cl, zero], axis=-1)
    e_n = jnp.stack([-sb * cl, -sb * sl, cb + zero], axis=-1)
    return e_r, e_e, e_n


@jit_when_concrete
def arm_vectors(det: Detector, t: Float[ArrayLike, "*t"] = 0.0):
    """Unit vectors of arms l and m at time t [s], each of shape (*t, 3)."""
    _, e_e, e_n = _site_basis(det, t)
    g2 = det.gamma + det.zeta
    # jnp (not math) so gamma and zeta may be traced: jit inputs and design gradients.
    l_arm = jnp.cos(det.gamma)[..., None] * e_e + jnp.sin(det.gamma)[..., None] * e_n
    m_arm = jnp.cos(g2)[..., None] * e_e + jnp.sin(g2)[..., None] * e_n
    return l_arm, m_arm


@jit_when_concrete
def detector_tensor(det: Detector, t: Float[ArrayLike, "*t"] = 0.0) -> Float[Array, "*t 3 3"]:
    """D(t) = (l l - m m)/2 in the geocentric inertial frame."""
    l_arm, m_arm = arm_vectors(det, t)
    outer = lambda a: a[..., :, None] * a[..., None, :]  # noqa: E731
    return 0.5 * (outer(l_arm) - outer(m_arm))


@jit_when_concrete
def position(det: Detector, t: Float[ArrayLike, "*t"] = 0.0) -> Float[Array, "*t 3"]:
    """Detector position r(t) = R e_r(t) in light-seconds [s]."""
    e_r, _, _ = _site_basis(det, t)
    return R_EARTH_S * e_r


@jit_when_concrete
def source_direction(theta: Float[ArrayLike, "*s"], phi: Float[ArrayLike, "*s"]) -> Float[Array, "*s 3"]:
    """Unit vector n(theta, phi) pointing to the source (polar angle theta, azimuth phi, rad)."""
    st = jnp.sin(theta)
    return jnp.stack([st * jnp.cos(phi), st * jnp.sin(phi), jnp.cos(theta) + 0.0 * st], axis=-1)


@jit_when_concrete
def polarization_axes(theta, phi, psi):
    """The axes (X, Y) of the module docstring, each of shape (..., 3)."""
    ct, st = jnp.cos(theta), jnp.sin(theta)
    cp, sp = jnp.cos(phi), jnp.sin(phi)
    e_theta = jnp.stack([ct * cp, ct * sp, -st], axis=-1)
    e_phi = jnp.stack([-sp, cp, 0.0 * sp], axis=-1)
    x_ax = jnp.cos(psi)[..., None] * e_phi + jnp.sin(psi)[..., None] * e_theta
    y_ax = -jnp.cross(source_direction(theta, phi), x_ax)
    return x_ax, y_ax


@jit_when_concrete
def antenna_pattern(
    det: Detector,
    theta: Float[ArrayLike, "*s"],
    phi: Float[ArrayLike, "*s"],
    psi: Float[ArrayLike, "*s"],
    t: Float[ArrayLike, "*s"] = 0.0,
) -> tuple[Float[Array, "*s"], Float[Array, "*s"]]:
    """Antenna patterns (F+, Fx) at time t [s] for the source angles (rad), broadcast together.

    The angles are not broadcast against t before the trigonometry, so one event observed
    at many times (a frequency grid) costs one set of polarization axes.

    Uses F+ = (X.D.X - Y.D.Y) and Fx = 2 X.D.Y, which is D : e+ and D : ex written with
    the arm projections (l.X etc.), avoiding any 3x3 tensor per frequency.
    """
    x_ax, y_ax = polarization_axes(
        *jnp.broadcast_arrays(*(jnp.asarray(a, dtype=float) for a in (theta, phi, psi)))
    )
    l_arm, m_arm = arm_vectors(det, t)
    lx, ly = jnp.sum(l_arm * x_ax, -1), jnp.sum(l_arm * y_ax, -1)
    mx, my = jnp.sum(m_arm * x_ax, -1), jnp.sum(m_arm * y_ax, -1)
    f_plus = 0.5 * (lx**2 - ly**2 - mx**2 + my**2)
    f_cross = lx * ly - mx * my
    return f_plus, f_cross


# --- Named sites ---------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Site:
    """A detector site and orientation: vertex latitude/longitude and arm angle, in degrees.

    `gamma_deg` is the angle of arm l from local East towards North; arm m is at
    gamma + zeta (L: zeta = 90, triangle: 60, arms l, m of the first interferometer).
    """

    latitude_deg: float
    longitude_deg: float
    gamma_deg: float
    shape: str
    """"L" (one L-shaped interferometer) or "triangle" (three V's, zeta = 60 deg)."""
    curve: str
    """Default noise curve (a name of `jaxsiren.gw.psd.BUILTIN_CURVES`)."""
    source: str


def _lal(lat_rad, lon_rad, x_azimuth_rad):
    # LALSuite LALDetectors.h gives the x-arm azimuth clockwise from North; ours is the
    # angle from East towards North (gamma = pi/2 - azimuth), and y = x + 90 deg (zeta).
    return math.degrees(lat_rad), math.degrees(lon_rad), math.degrees(math.pi / 2 - x_azimuth_rad)


SITES: dict[str, Site] = {
    # The paper's Table 1 (= gwbench 0.8.9 built-in locations ET1, C, S; physics_facts.md 5).
    "ET": Site(*map(math.degrees, (0.76151183984, 0.18333805213, math.pi - 0.33916285222)),
               "triangle", "ET-D", "paper Table 1 (gwbench ET1: the Virgo site placeholder)"),
    "CE-USA": Site(math.degrees(0.764918), math.degrees(-1.9691740), 0.0, "L", "CE2-40-CBO",
                   "paper Table 1 (gwbench C, Idaho)"),
    "CE-AUS": Site(math.degrees(-0.593412), math.degrees(2.5307270), 45.0, "L", "CE2-40-CBO",
                   "paper Table 1 (gwbench S, New South Wales)"),
    # ET candidate sites. Sardinia (Sos Enattos) and Meuse-Rhine: GWFAST 1.1.2 ETS/ETMR and
    # gwbench 0.8.9 ETS/ETN (the same points). Orientation 0 (arm l along East) is our
    # choice for the triangles; for 2L see `et_2l`.
    "ET-Sardinia": Site(math.degrees(0.70714923527), math.degrees(0.1643518379), 0.0, "triangle",
                        "ET-10-XYL", "GWFAST ETS / gwbench ETS (Sos Enattos)"),
    "ET-Meuse-Rhine": Site(math.degrees(0.8852843261164), math.degrees(0.1033331879917), 0.0, "triangle",
                           "ET-10-XYL", "GWFAST ETMR / gwbench ETN"),
    # Lusatia: no vertex has been published; the town centre of Wittichenau, beside the
    # Hoske exploratory borehole (einstein-teleskop.de), good to ~10 km.
    "ET-Lusatia": Site(51.3853, 14.2437, 0.0, "triangle", "ET-10-XYL",
                       "approximate: Wittichenau (Hoske borehole); no official vertex"),
    # 2G sites, LALSuite lal/lib/tools/LALDetectors.h (vertex and x-arm azimuth, radians).
    "LIGO-Hanford": Site(*_lal(0.81079526383, -2.08405676917, 5.65487724844), "L", "A+",
                         "LALDetectors.h LHO_4k"),
    "LIGO-Livingston": Site(*_lal(0.53342313506, -1.58430937078, 4.40317772346), "L", "A+",
                            "LALDetectors.h LLO_4k"),
    "LIGO-India": Site(*_lal(0.34231676739, 1.34444215058, 5.80120119264), "L", "A+",
                       "LALDetectors.h LIO_4k (LAL: hypothetical, not the actual site)"),
    "Virgo": Site(*_lal(0.76151183984, 0.18333805213, 0.33916285222), "L", "V+", "LALDetectors.h VIRGO"),
    "KAGRA": Site(*_lal(0.6355068497, 2.396441015, 1.054113), "L", "K+",
                  "LALDetectors.h KAGRA (arm tilts ignored)"),
}  # fmt: skip

SHAPES = {"L": math.pi / 2, "triangle": math.pi / 3}


def l_shaped(name: str, latitude, longitude, gamma, curve: NoiseCurve, noise_scale=1.0) -> Detector:
    """An L-shaped interferometer (zeta = pi/2) at a vertex; angles in rad."""
    return Detector(name, longitude, latitude, gamma, math.pi / 2, curve, noise_scale)


def triangle(
    name: str, latitude, longitude, gamma, curve: NoiseCurve, noise_scale=1.0
) -> tuple[Detector, ...]:
    """Three co-located V-shaped interferometers (zeta = pi/3) at gamma, gamma + 2pi/3, gamma + 4pi/3 [rad].

    Names are `name` + 1, 2, 3. (Co-located: the few-km offsets of the corner stations
    are below the quadrature's timing resolution for BNS.)
    """
    return tuple(
        Detector(f"{name}{k + 1}", longitude, latitude, gamma + 2.0 * math.pi * k / 3.0, math.pi / 3, curve,
                 noise_scale)
        for k in range(3)
    )  # fmt: skip


def site_detectors(
    site: str | Site, *, name: str | None = None, curve: NoiseCurve | None = None, **override
) -> tuple[Detector, ...]:
    """The interferometers of a named site (`SITES`) or a `Site`; `override` replaces any of
    latitude_deg, longitude_deg, gamma_deg, shape, and `curve` the default noise curve."""
    if isinstance(site, str):
        if site not in SITES:
            raise ValueError(f"unknown site {site!r}; named sites are {sorted(SITES)}")
        name = site if name is None else name
        site = SITES[site]
    site = dataclasses.replace(site, **override)
    if site.shape not in SHAPES:
        raise ValueError(f"shape must be one of {sorted(SHAPES)}, got {site.shape!r}")
    check_range("latitude [deg]", site.latitude_deg, -90.0, 90.0)
    check_range("longitude [deg]", site.longitude_deg, -360.0, 360.0)
    curve = noise_curve(site.curve) if curve is None else curve
    geo = (math.radians(site.latitude_deg), math.radians(site.longitude_deg), math.radians(site.gamma_deg))
    name = name or "det"
    if site.shape == "L":
        return (l_shaped(name, *geo, curve),)
    return triangle(name, *geo, curve)


def et_2l(angle_deg: float = 0.0, curve: NoiseCurve | None = None) -> tuple[Detector, ...]:
    """ET as two 15 km L's, Sardinia and Meuse-Rhine (Branchesi et al. 2023, arXiv:2303.15923).

    As GWFAST 1.1.2 encodes them (ETSL, ETMRLpar, ETMRL45d): arm bisectors at 45 deg from
    local East at Sardinia and at 45 + `angle_deg` at Meuse-Rhine ("aligned": 0, or 45).
    Noise: ET-15-XYL (one 15 km L of the ET 2020 xylophone design).
    """
    curve = noise_curve("ET-15-XYL") if curve is None else curve
    s, m = SITES["ET-Sardinia"], SITES["ET-Meuse-Rhine"]
    rad = math.radians
    return (
        l_shaped("ET-L-Sardinia", rad(s.latitude_deg), rad(s.longitude_deg), 0.0, curve),
        l_shaped("ET-L-Meuse-Rhine", rad(m.latitude_deg), rad(m.longitude_deg), rad(angle_deg), curve),
    )


# Paper Table 1 = gwbench built-in sites ET1, C, S (more digits there; physics_facts.md 5).
_ET_SITE = dict(longitude=0.18333805213, latitude=0.76151183984, gamma=math.pi - 0.33916285222)
_CE_USA = dict(longitude=-1.9691740, latitude=0.764918, gamma=0.0)
_CE_AUS = dict(longitude=2.5307270, latitude=-0.593412, gamma=math.pi / 4)


def et_triangle(curve: NoiseCurve | None = None, *, prefix: str = "ET", **site) -> tuple[Detector, ...]:
    """ET as three co-located V-shaped interferometers: gamma, gamma + 2pi/3, gamma + 4pi/3, zeta = pi/3.

    `site` overrides longitude, latitude and gamma of the paper's site.
    """
    curve = curve if curve is not None else noise_curve("ET-D")
    s = {**_ET_SITE, **site}
    return tuple(
        Detector(
            name=f"{prefix}{k + 1}",
            longitude=s["longitude"],
            latitude=s["latitude"],
            gamma=s["gamma"] + 2.0 * math.pi * k / 3.0,
            zeta=math.pi / 3.0,
            noise=curve,
        )
        for k in range(3)
    )


def cosmic_explorer(site: str = "USA", curve: NoiseCurve | None = None) -> Detector:
    """An L-shaped CE-like detector at the paper's "USA" (Idaho) or "AUS" (New South Wales) site."""
    sites = {"USA": _CE_USA, "AUS": _CE_AUS}
    if site not in sites:
        raise ValueError(f"site must be one of {sorted(sites)}, got {site!r}")
    curve = curve if curve is not None else noise_curve("CE2-40-CBO")
    return Detector(name=f"CE-{site}", zeta=math.pi / 2.0, noise=curve, **sites[site])
