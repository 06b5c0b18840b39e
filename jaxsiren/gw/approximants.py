r"""Waveform approximants by name: jaxsiren's TaylorF2 (the paper's) and ripple's IMR models.

Every approximant gives the strain of one event in one interferometer,
$\tilde h_I(f) = [F_I^+ \tilde h_+(f) + F_I^\times \tilde h_\times(f)]\,
e^{2\pi i f (t_c - \hat n\cdot\vec r_I(t(f)))}$, with the patterns and the detector position
taken at the time t(f) at which frequency f is emitted. The phase convention is the
paper's and gwbench's ($e^{+i\Phi_{PN}}$); ripple's waveforms are given in LAL's
($e^{-i\Phi}$), so they enter complex-conjugated.

* ``"TaylorF2"``: `jaxsiren.gw.waveform` (paper Eq. 7): 3.5PN, non-spinning, no tides, cut
  at 2 f_LSO, dated by the Newtonian t(f). The paper's default, bit for bit.
* ``"IMRPhenomD"`` (Husa et al. 2016, PRD 93, 044006; Khan et al. 2016, PRD 93, 044007),
  ``"IMRPhenomXAS"`` (Pratten et al. 2020, PRD 102, 064001): aligned-spin BBH (2,2) modes.
* ``"IMRPhenomD_NRTidalv2"`` (Dietrich et al. 2019, PRD 100, 044003): IMRPhenomD with
  tidal phase and amplitude corrections, for binaries with neutron stars.

Higher modes are not here yet (ripple 0.4.1's IMRPhenomXHM compiles too slowly for this
package's tests); `Approximant.dominant_mode` is the contract a higher-mode model will
break (`jaxsiren.gw.network.polarisation_snr2`).

All three come from ripple (``ripplegw``; Edwards et al. 2023, arXiv:2302.05329), run to
their own cut-off frequency (Mf = 0.2 for the PhenomD family, 0.3 for PhenomX), and are
dated by the stationary-phase time $t(f) = t_c + \Psi'(f)/2\pi$ of their (2,2) phase,
taken by forward-mode autodiff in f.
"""

import dataclasses
import functools
import importlib
from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from jaxsiren.constants import MSUN_S
from jaxsiren.gw.detectors import Detector, antenna_pattern, position, source_direction
from jaxsiren.gw.waveform import (
    SPIN_TIDE_NAMES,
    SourceParams,
    f_lso,
    observation_time,
    spin_or_tide,
    strain,
    strain_envelope,
)

F_REF = 20.0
"""Reference frequency of ripple's phases [Hz] (our choice). It moves where phi_c and the
peak-aligned t_c are defined, so it changes no marginalised error."""

ETA_SHRINK = 1e-12
r"""ripple's waveforms read the mass difference $\delta = \sqrt{1 - 4\eta}$, whose derivative
is infinite at $\eta = 1/4$ (autodiff gives NaN there). They are evaluated at
$\eta (1 - 10^{-12})$ (our regularisation): $\delta \approx 10^{-6}$ at equal masses, a
waveform change of order $10^{-12}$, and a finite $\partial h/\partial\eta$ that is the
equal-mass limit of the derivative when the two bodies have equal spins and tides (h then
reads $\delta^2$ alone). Where a model reads $\delta$ itself its $\eta$-derivative is
infinite at $\eta = 1/4$ in the model, not in the code: IMRPhenomD_NRTidalv2's taper
starts at a merger frequency fitted in $q = 1 + 2\delta + \dots$, so above ~1.5 kHz a BNS
of exactly equal masses gets a derivative ~$1/\delta = 10^6$ times too large, and a
Fisher matrix over eta that is not meaningful there. Give such a model eta < 1/4."""


@dataclasses.dataclass(frozen=True)
class Approximant:
    """A waveform model: what it reads, where it stops, and its strain in one detector."""

    name: str
    reads: tuple[str, ...]
    """The spin and tide fields of `SourceParams` it depends on (the Fisher may take these)."""
    dominant_mode: bool
    r"""Only the (2, +-2) modes: $h_+ \propto (1+v^2)/2$, $h_\times \propto i v$ times one
    complex function of f, so |h|^2 is (1+v^2)^2 P + 4 v^2 X (`polarisation_snr2`)."""
    f_upper: Callable[[SourceParams], Array]
    """Its last frequency [Hz] (the inner products' top, before the noise curve's)."""
    strain: Callable
    """(ev, det, f, earth_rotation) -> complex strain [1/Hz] of one event (scalar fields)."""
    envelope: Callable
    """The strain without the phase factor that d_L, v and psi do not move (`strain_envelope`
    for TaylorF2; the strain itself where computing the envelope would cost as much)."""
    ripple: tuple[tuple[str, str], ...] = ()
    """The ripple functions it calls, as (module under ``ripplegw.waveforms.cbc``, name)."""
    source: Callable | None = None
    """(ev, f [1-D], earth_rotation) -> `Polarisations`: the part of `strain` that no
    detector changes, which detectors sharing a frequency grid then share (`project`);
    None where `strain` is cheaper whole (TaylorF2's closed form)."""


@functools.cache
def _ripple(module: str, function: str) -> Callable:
    """ripple's `function` of ``ripplegw.waveforms.cbc.<module>``, imported on first use:
    ripple's package imports all its waveforms and scipy.interpolate, which a TaylorF2 run
    never needs. `approximant` imports it, outside any trace: ripple builds
    tables with jax.numpy at import, which inside a jit trace would become tracers."""
    return getattr(importlib.import_module(f"ripplegw.waveforms.cbc.{module}"), function)


def _eta_for_ripple(ev: SourceParams):
    return jnp.asarray(ev.eta) * (1.0 - ETA_SHRINK)


def _cut(m_f: float):
    def f_upper(ev: SourceParams):
        return m_f / (ev.total_mass * MSUN_S)

    return f_upper


def _with_exact_cut(gen, f_cut, f):
    """ripple's h(f) [LAL convention] on nodes f of any spacing: evaluated at min(f, f_cut),
    with two nodes 1 microHz apart put in front (then dropped). ripple's PhenomD family
    puts its cut on the grid spacing f[1] - f[0]; with these nodes it is f_cut to 1e-6 Hz.
    Beyond the cut the integrand has zero quadrature weight (`jaxsiren.gw.network`), and
    the clamp keeps it, and its derivatives, finite there."""
    f = jnp.minimum(f, 0.9999 * f_cut)
    lead = jnp.stack([f[0] * 0.5, f[0] * 0.5 + 1e-6])
    out = gen(jnp.concatenate([lead, f]))
    return jax.tree.map(lambda h: h[2:], out)


AMPLITUDE_FLOOR = 1e-12
"""Below this fraction of its peak amplitude, a waveform's t(f) is taken as t_c (`_dated`)."""


def _dated(h0_of, ev: SourceParams, f, earth_rotation: bool, timed_of=None):
    """(h0(f) in our convention, t(f) [s]) with $t = t_c + \\Psi'(f)/2\\pi$, $\\Psi = \\arg h_0$,
    from one forward-mode pass in f (t = t_c without Earth rotation). `timed_of`, if given,
    is a function of f with the phase of h0 and any amplitude, which the pass uses instead."""
    if not earth_rotation:
        h0 = h0_of(f)
        return h0, observation_time(ev, f, False)
    if timed_of is not None:
        _, t = _dated(timed_of, ev, f, earth_rotation)
        return h0_of(f), t
    h0, dh0 = jax.jvp(h0_of, (f,), (jnp.ones_like(f),))
    # Psi' = Im(h0* h0')/|h0|^2, on h0 scaled by its peak (held fixed: the ratio does not
    # depend on it). Where |h0| is below AMPLITUDE_FLOOR of the peak (a taper's tail, ~1e-24
    # of the SNR^2 or less) Psi' is set to 0: there |h0|^2 underflows in the derivatives of
    # the ratio (0/0 in a Fisher matrix's Jacobian), and t(f) moves nothing measurable.
    scale = jax.lax.stop_gradient(jnp.max(jnp.abs(h0))) + 1e-300
    hn, dn = h0 / scale, dh0 / scale
    a2 = hn.real**2 + hn.imag**2
    ok = a2 > AMPLITUDE_FLOOR**2
    dpsi = jnp.where(ok, jnp.imag(jnp.conj(hn) * dn) / jnp.where(ok, a2, 1.0), 0.0)
    return h0, ev.tc + dpsi / (2.0 * jnp.pi)


class Polarisations(NamedTuple):
    """What a waveform gives before any detector: $h_+(f)$ and $h_\\times(f)$ [1/Hz] at the
    geocentre, and the time t(f) [s] at which each frequency is emitted."""

    h_plus: Array
    h_cross: Array
    t: Array


def project(ev: SourceParams, det: Detector, f, pol: Polarisations):
    """The strain in `det`: $[F^+ h_+ + F^\\times h_\\times] e^{2\\pi i f (t_c - \\hat n
    \\cdot\\vec r(t))}$, with the patterns and position at each frequency's t(f)."""
    f_plus, f_cross = antenna_pattern(det, ev.theta, ev.phi, ev.psi, pol.t)
    delay = jnp.sum(source_direction(ev.theta, ev.phi) * position(det, pol.t), axis=-1)
    phase = jnp.exp(2j * jnp.pi * f * (ev.tc - delay))
    return (f_plus * pol.h_plus + f_cross * pol.h_cross) * phase


def _dominant(ripple_h0, f_upper, ripple_timed=None):
    """The detector-independent `Polarisations` of a (2,2)-mode ripple model
    `ripple_h0(ev, f)` (LAL convention), on 1-D frequencies f; `ripple_timed`, if given,
    a model of the same phase that t(f) is taken from (`_dated`)."""

    def source(ev: SourceParams, f, earth_rotation: bool = True) -> Polarisations:
        f_cut = jax.lax.stop_gradient(f_upper(ev))

        def ours(model):  # ours = conj(LAL's), with phi_c applied below
            return lambda freq: jnp.conj(_with_exact_cut(lambda x: model(ev, x), f_cut, freq))

        timed = None if ripple_timed is None else ours(ripple_timed)
        h0, t = _dated(ours(ripple_h0), ev, f, earth_rotation, timed)
        h0 = h0 * jnp.exp(-2j * ev.phic)
        return Polarisations(0.5 * (1.0 + ev.v**2) * h0, 1j * ev.v * h0, t)

    return source


def _projected(source):
    """A strain function (ev, det, f of any shape, earth_rotation) from a `source`."""

    def strain_of(ev: SourceParams, det: Detector, f, earth_rotation: bool = True):
        shape = jnp.shape(f)
        f = jnp.ravel(jnp.asarray(f))
        return project(ev, det, f, source(ev, f, earth_rotation)).reshape(shape)

    return strain_of


_D = ("IMRPhenomD.IMRPhenomD", "gen_IMRPhenomD")
_XAS = ("IMRPhenomX.IMRPhenomXAS", "gen_IMRPhenomXAS")
_NRT = ("IMRPhenom_NRTidal.IMRPhenomD_NRTidalv2", "gen_IMRPhenomD_NRTidalv2")


def _spins(ev):
    return spin_or_tide(ev, "chi1"), spin_or_tide(ev, "chi2")


def _aligned_spin(function: tuple[str, str]):
    """A ripple BBH model of parameters (M_c, eta, chi1, chi2, d_L, t_c = 0, phi_c = 0)."""

    def h0(ev, f):
        p = [ev.mc, _eta_for_ripple(ev), *_spins(ev), ev.dl, 0.0, 0.0]
        return _ripple(*function)(f, jnp.stack(jnp.broadcast_arrays(*p)), F_REF)

    return h0


def _phenom_d_nrtidalv2(ev, f, taper: bool = True):
    tides = spin_or_tide(ev, "lambda1"), spin_or_tide(ev, "lambda2")
    p = [ev.mc, _eta_for_ripple(ev), *_spins(ev), *tides, ev.dl, 0.0, 0.0]
    gen = _ripple(*_NRT)
    return gen(f, jnp.stack(jnp.broadcast_arrays(*p)), F_REF, use_lambda_tildes=False, no_taper=not taper)


def _phenom_d_nrtidalv2_untapered(ev, f):
    """NRTidalv2 without its Planck taper: the same phase. Its t(f) is taken from this:
    ripple's taper has a custom derivative whose own derivative is NaN just above the
    merger frequency (exp overflow inside jnp.where), which the Fisher matrix of t(f)
    needs; the taper multiplies the amplitude only."""
    return _phenom_d_nrtidalv2(ev, f, taper=False)


def _ripple_dominant(name, gen, m_f, reads, module, timed=None):
    upper = _cut(m_f)
    source = _dominant(gen, upper, timed)
    fn = _projected(source)
    return Approximant(name, reads, True, upper, fn, fn, (module,), source)


WAVEFORMS: dict[str, Approximant] = {
    "TaylorF2": Approximant("TaylorF2", (), True, f_lso, strain, strain_envelope),
    "IMRPhenomD": _ripple_dominant("IMRPhenomD", _aligned_spin(_D), 0.2, SPIN_TIDE_NAMES[:2], _D),
    "IMRPhenomXAS": _ripple_dominant("IMRPhenomXAS", _aligned_spin(_XAS), 0.3, SPIN_TIDE_NAMES[:2], _XAS),
    "IMRPhenomD_NRTidalv2": _ripple_dominant(
        "IMRPhenomD_NRTidalv2", _phenom_d_nrtidalv2, 0.2, SPIN_TIDE_NAMES, _NRT, _phenom_d_nrtidalv2_untapered
    ),
}
DEFAULT_WAVEFORM = "TaylorF2"


def approximant(name: str) -> Approximant:
    """The waveform model called `name` (`WAVEFORMS`); a clear error listing them otherwise."""
    if name not in WAVEFORMS:
        raise ValueError(f"unknown waveform {name!r}; available waveforms are {sorted(WAVEFORMS)}")
    model = WAVEFORMS[name]
    for module, function in model.ripple:
        _ripple(module, function)
    return model


def waveform_strain(
    ev: SourceParams, det: Detector, f: Float[Array, "*f"], name: str = DEFAULT_WAVEFORM,
    earth_rotation: bool = True,
):  # fmt: skip
    """Complex strain [1/Hz] of one event in `det` with the waveform called `name` (one
    compiled program per waveform, detector noise and shape of f)."""
    approximant(name)
    return _waveform_strain(ev, det, f, name, earth_rotation)


# Plain jax.jit, as `strain` called on values compiles (`jit_when_concrete`): TaylorF2 by
# name is then `strain` bit for bit.
@functools.partial(jax.jit, static_argnames=("name", "earth_rotation"))
def _waveform_strain(ev, det, f, name, earth_rotation):
    return WAVEFORMS[name].strain(ev, det, f, earth_rotation)
