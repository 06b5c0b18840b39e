r"""Restricted 3.5PN TaylorF2 strain of a non-spinning binary in one interferometer (paper Eq. 7).

$\tilde h_I(f) = A f^{-7/6} [(1+v^2) F_I^+ + 2 i v F_I^\times]
\exp\{i[2\pi f (t_c - \hat n\cdot\vec r_I) - \pi/4 - 2\phi_c + \Phi_{PN}(f)]\}$,

with $A = \sqrt{5\pi/96}\,\pi^{-7/6} \mathcal{M}_c^{5/6}/d_L$, $v = \cos\iota$, the patterns and
the detector position taken at $t_f = t_c - (5/256)\mathcal{M}_c^{-5/3}(\pi f)^{-8/3}$.
The complex factor equals the paper's $Q_I e^{-i\phi_{I,(2,0)}}$; written this way it has no
branch cut where $F^+$ changes sign as the Earth turns.

Two misprints of the paper are corrected (physics_facts.md section 0): the PN sum runs
over $(2\pi M f_{orb})^{(i-5)/3}$, not $^{i/3}$; and the propagation phase is
$-2\pi f \hat n\cdot\vec r$ for $\hat n$ pointing to the source.

Units: masses in Msun (detector frame), d_L in Mpc, f in Hz, t in s; inside, G = c = 1
with masses and distances in seconds.
"""

import dataclasses

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from jaxsiren._checks import check_range
from jaxsiren._compile import jit_when_concrete
from jaxsiren.constants import EULER_GAMMA, MPC_S, MSUN_S
from jaxsiren.gw.detectors import Detector, antenna_pattern, position, source_direction

# The nine parameters in the paper's order (Sec. 2.2).
PARAMETER_NAMES = ("tc", "phic", "mc", "eta", "theta", "phi", "psi", "v", "dl")
# Aligned spins and tidal deformabilities: fields of `SourceParams` that default to 0 and
# that only the waveforms depending on them read (`jaxsiren.gw.approximants`).
SPIN_TIDE_NAMES = ("chi1", "chi2", "lambda1", "lambda2")


MC_RANGE = (1e-6, 1e6)
"""Chirp masses a `SourceParams` accepts [Msun] (our bound): beyond them the waveform's
times and frequencies (~ M_c^(-5/3), 1/M) overflow float64, and no source of a ground-based
detector's band lies near either end (1e6 Msun merges below 0.01 Hz)."""


class SourceParams(eqx.Module):
    """Parameters of one event or a batch (every field an array of the same shape)."""

    mc: Float[ArrayLike, "*n"]
    """Detector-frame (redshifted) chirp mass [Msun]."""
    eta: Float[ArrayLike, "*n"]
    """Symmetric mass ratio m1 m2/(m1 + m2)^2, in (0, 1/4]."""
    dl: Float[ArrayLike, "*n"]
    """Luminosity distance [Mpc]."""
    theta: Float[ArrayLike, "*n"]
    """Polar angle of the source direction in the geocentric frame [rad]."""
    phi: Float[ArrayLike, "*n"]
    """Azimuth of the source direction [rad]."""
    psi: Float[ArrayLike, "*n"]
    """Polarization angle [rad]."""
    v: Float[ArrayLike, "*n"]
    """Cosine of the inclination, v = cos(iota), in [-1, 1]."""
    tc: Float[ArrayLike, "*n"] = 0.0
    """Coalescence time [s]; t = 0 is when Earth-fixed and inertial axes coincide."""
    phic: Float[ArrayLike, "*n"] = 0.0
    """Coalescence phase [rad]."""
    chi1: Float[ArrayLike, "*n"] | None = None
    """Dimensionless spin of the heavier body along the orbital angular momentum, in [-1, 1]
    (None: 0). The spins and tides default to None, no leaf at all, so an event of the
    paper's nine parameters is the same pytree as before they existed (`spin_or_tide`)."""
    chi2: Float[ArrayLike, "*n"] | None = None
    """Dimensionless aligned spin of the lighter body, in [-1, 1] (None: 0)."""
    lambda1: Float[ArrayLike, "*n"] | None = None
    """Dimensionless tidal deformability of the heavier body, >= 0 (None: 0, a black hole)."""
    lambda2: Float[ArrayLike, "*n"] | None = None
    """Dimensionless tidal deformability of the lighter body, >= 0 (None: 0)."""

    @property
    def total_mass(self) -> Float[Array, "*n"]:
        """Detector-frame total mass M = Mc eta^(-3/5) [Msun]."""
        return jnp.asarray(self.mc) * jnp.asarray(self.eta) ** -0.6

    def validate(self) -> "SourceParams":
        """Raise ValueError naming the first parameter outside its range; returns self.

        Only concrete arrays are checked; call this eagerly before jitted code, which
        would otherwise turn a bad input into NaN.
        """
        check_range("mc [Msun]", self.mc, *MC_RANGE)
        check_range("eta", self.eta, 0.0, 0.25, lo_open=True)
        check_range("dl [Mpc]", self.dl, 0.0, jnp.inf, lo_open=True, hi_open=True)
        check_range("v = cos(iota)", self.v, -1.0, 1.0)
        for name in ("chi1", "chi2"):
            check_range(name, spin_or_tide(self, name), -1.0, 1.0)  # the Kerr bound
        for name in ("lambda1", "lambda2"):
            check_range(name, spin_or_tide(self, name), 0.0, jnp.inf, hi_open=True)
        for name in ("theta", "phi", "psi", "tc", "phic"):
            check_range(name, getattr(self, name), -jnp.inf, jnp.inf, lo_open=True, hi_open=True)
        return self


SOURCE_FIELDS = tuple(f.name for f in dataclasses.fields(SourceParams))
"""Field order of `SourceParams` (its positional arguments)."""


def spin_or_tide(ev: SourceParams, name: str):
    """The spin or tide field `name` of `ev`, 0.0 where it is None (not given)."""
    x = getattr(ev, name)
    return 0.0 if x is None else x


@jit_when_concrete
def f_lso(ev: SourceParams) -> Float[Array, "*n"]:
    """2 f_LSO = 1/(6^(3/2) pi M) [Hz], M the detector-frame total mass: the paper's f_upper."""
    return 1.0 / (6.0**1.5 * jnp.pi * ev.total_mass * MSUN_S)


@jit_when_concrete
def time_to_merger(mc: Float[ArrayLike, "*n"], f: Float[ArrayLike, "*n"]) -> Float[Array, "*n"]:
    r"""Newtonian time to merger $t_c - t_f = (5/256) \mathcal{M}_c^{-5/3} (\pi f)^{-8/3}$ [s].

    Mc is the detector-frame chirp mass in Msun, f in Hz (paper Sec. 2.1).
    """
    return (
        (5.0 / 256.0) * (jnp.asarray(mc) * MSUN_S) ** (-5.0 / 3.0) * (jnp.pi * jnp.asarray(f)) ** (-8.0 / 3.0)
    )


@jit_when_concrete
def pn_phase(
    mc: Float[ArrayLike, ""], eta: Float[ArrayLike, ""], f: Float[ArrayLike, "*f"]
) -> Float[Array, "*f"]:
    r"""3.5PN TaylorF2 phase [rad], $\Phi = \frac{3}{128\eta x^5}\sum_{i=0}^7 \psi_i x^i$.

    $x = (\pi M f)^{1/3}$, M the detector-frame total mass. Coefficients: Sathyaprakash &
    Schutz 2009 (Living Rev. Rel. 12, 2), as Eq. 3.18 of
    Buonanno et al. 2009 (arXiv:0907.0700) with $\psi_5 \propto 1 + 3\ln(x/x_{LSO})$,
    $x_{LSO} = 6^{-1/2}$ (physics_facts.md 1.2). It is $2\Psi(f/2)$ of the paper at phi_c = 0.
    """
    eta = jnp.asarray(eta)
    m_s = jnp.asarray(mc) * eta**-0.6 * MSUN_S
    x = (jnp.pi * m_s * jnp.asarray(f)) ** (1.0 / 3.0)
    pi = jnp.pi
    log_x = jnp.log(x)
    psi2 = 3715.0 / 756.0 + 55.0 / 9.0 * eta
    psi3 = -16.0 * pi
    psi4 = 15293365.0 / 508032.0 + 27145.0 / 504.0 * eta + 3085.0 / 72.0 * eta**2
    psi5 = pi * (38645.0 / 756.0 - 65.0 / 9.0 * eta) * (1.0 + 3.0 * (log_x + 0.5 * jnp.log(6.0)))
    psi6 = (
        11583231236531.0 / 4694215680.0
        - 640.0 / 3.0 * pi**2
        - 6848.0 / 21.0 * EULER_GAMMA
        + eta * (-15737765635.0 / 3048192.0 + 2255.0 / 12.0 * pi**2)
        + 76055.0 / 1728.0 * eta**2
        - 127825.0 / 1296.0 * eta**3
        - 6848.0 / 21.0 * (jnp.log(4.0) + log_x)
    )
    psi7 = pi * (77096675.0 / 254016.0 + 378515.0 / 1512.0 * eta - 74045.0 / 756.0 * eta**2)
    series = 1.0 + x**2 * (psi2 + x * (psi3 + x * (psi4 + x * (psi5 + x * (psi6 + x * psi7)))))
    return 3.0 / (128.0 * eta * x**5) * series


@jit_when_concrete
def amplitude(ev: SourceParams) -> Float[Array, "*n"]:
    r"""$A = \sqrt{5\pi/96}\,\pi^{-7/6}\mathcal{M}_c^{5/6}/d_L$ (paper Eq. 8).

    In s^(-1/6) (G = c = 1), so that A f^(-7/6) is in 1/Hz.
    """
    mc_s = jnp.asarray(ev.mc) * MSUN_S
    return (
        jnp.sqrt(5.0 * jnp.pi / 96.0)
        * jnp.pi ** (-7.0 / 6.0)
        * mc_s ** (5.0 / 6.0)
        / (jnp.asarray(ev.dl) * MPC_S)
    )


@jit_when_concrete
def polarization_factor(v, f_plus, f_cross):
    r"""$(1+v^2)F^+ + 2ivF^\times = Q e^{-i\phi_{(2,0)}}$ (paper Eqs. 9 and 11)."""
    return (1.0 + v**2) * f_plus + 2j * v * f_cross


@jit_when_concrete(static_argnames=("earth_rotation",))
def observation_time(ev: SourceParams, f: Float[ArrayLike, "*f"], earth_rotation: bool = True):
    """Time [s] at which frequency f is emitted: t_f with Earth rotation, t_c without."""
    f = jnp.asarray(f)
    if earth_rotation:
        return ev.tc - time_to_merger(ev.mc, f)
    return jnp.broadcast_to(jnp.asarray(ev.tc, dtype=f.dtype), f.shape)


# Fields of `SourceParams` that the strain's phase Phi_I(f) does not depend on: they
# enter through the amplitude and the antenna patterns only (`strain_envelope`).
PHASE_FREE_FIELDS = ("dl", "v", "psi")


@jit_when_concrete(static_argnames=("earth_rotation",))
def strain_phase(ev: SourceParams, det: Detector, f: Float[ArrayLike, "*f"], earth_rotation: bool = True):
    r"""Phase [rad] of the strain in detector `det`:
    $\Phi_I(f) = 2\pi f (t_c - \hat n\cdot\vec r_I(t_f)) - \pi/4 - 2\phi_c + \Phi_{PN}(f)$.

    It depends on t_c, phi_c, M_c, eta, theta and phi, not on `PHASE_FREE_FIELDS`.
    """
    f = jnp.asarray(f)
    t = observation_time(ev, f, earth_rotation)
    delay = jnp.sum(source_direction(ev.theta, ev.phi) * position(det, t), axis=-1)
    return 2.0 * jnp.pi * f * (ev.tc - delay) - jnp.pi / 4.0 - 2.0 * ev.phic + pn_phase(ev.mc, ev.eta, f)


@jit_when_concrete(static_argnames=("earth_rotation",))
def strain_envelope(ev: SourceParams, det: Detector, f: Float[ArrayLike, "*f"], earth_rotation: bool = True):
    r"""The strain without its phase factor, $\tilde h_I(f) e^{-i\Phi_I(f)} = A f^{-7/6}
    [(1+v^2) F_I^+ + 2 i v F_I^\times]$ [1/Hz].

    $|e^{i\Phi_I}| = 1$ and $\Phi_I$ does not depend on `PHASE_FREE_FIELDS`, so |h|^2
    (the SNR) and every product $\partial_i h^* \partial_j h$ over those parameters (their
    Fisher matrix) are the same computed from this envelope, which costs about half the
    strain: no PN phase, time delay or complex exponential per frequency.
    """
    f = jnp.asarray(f)
    t = observation_time(ev, f, earth_rotation)
    f_plus, f_cross = antenna_pattern(det, ev.theta, ev.phi, ev.psi, t)
    return amplitude(ev) * f ** (-7.0 / 6.0) * polarization_factor(ev.v, f_plus, f_cross)


@jit_when_concrete(static_argnames=("earth_rotation",))
def strain(ev: SourceParams, det: Detector, f: Float[ArrayLike, "*f"], earth_rotation: bool = True):
    """Complex strain h_I(f) [1/Hz] of one event (scalar fields) in detector `det`:
    `strain_envelope` times exp(i `strain_phase`).

    With ``earth_rotation=False`` the detector is held at its orientation at t_c (the
    paper's simplified regime). Made for ``vmap`` over events; f may be any shape.
    """
    phase = strain_phase(ev, det, f, earth_rotation)
    return strain_envelope(ev, det, f, earth_rotation) * jnp.exp(1j * phase)
