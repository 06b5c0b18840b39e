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

import math

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from jaxsiren.constants import OMEGA_EARTH_RAD_S, R_EARTH_S
from jaxsiren.psd import NoiseCurve, noise_curve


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


def arm_vectors(det: Detector, t: Float[ArrayLike, "*t"] = 0.0):
    """Unit vectors of arms l and m at time t [s], each of shape (*t, 3)."""
    _, e_e, e_n = _site_basis(det, t)
    g2 = det.gamma + det.zeta
    l_arm = math.cos(det.gamma) * e_e + math.sin(det.gamma) * e_n
    m_arm = math.cos(g2) * e_e + math.sin(g2) * e_n
    return l_arm, m_arm


def detector_tensor(det: Detector, t: Float[ArrayLike, "*t"] = 0.0) -> Float[Array, "*t 3 3"]:
    """D(t) = (l l - m m)/2 in the geocentric inertial frame."""
    l_arm, m_arm = arm_vectors(det, t)
    outer = lambda a: a[..., :, None] * a[..., None, :]  # noqa: E731
    return 0.5 * (outer(l_arm) - outer(m_arm))


def position(det: Detector, t: Float[ArrayLike, "*t"] = 0.0) -> Float[Array, "*t 3"]:
    """Detector position r(t) = R e_r(t) in light-seconds [s]."""
    e_r, _, _ = _site_basis(det, t)
    return R_EARTH_S * e_r


def source_direction(theta: Float[ArrayLike, "*s"], phi: Float[ArrayLike, "*s"]) -> Float[Array, "*s 3"]:
    """Unit vector n(theta, phi) pointing to the source (polar angle theta, azimuth phi, rad)."""
    st = jnp.sin(theta)
    return jnp.stack([st * jnp.cos(phi), st * jnp.sin(phi), jnp.cos(theta) + 0.0 * st], axis=-1)


def polarization_axes(theta, phi, psi):
    """The axes (X, Y) of the module docstring, each of shape (..., 3)."""
    ct, st = jnp.cos(theta), jnp.sin(theta)
    cp, sp = jnp.cos(phi), jnp.sin(phi)
    e_theta = jnp.stack([ct * cp, ct * sp, -st], axis=-1)
    e_phi = jnp.stack([-sp, cp, 0.0 * sp], axis=-1)
    x_ax = jnp.cos(psi)[..., None] * e_phi + jnp.sin(psi)[..., None] * e_theta
    y_ax = -jnp.cross(source_direction(theta, phi), x_ax)
    return x_ax, y_ax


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
