r"""Fisher matrices of a batch of events by forward-mode autodiff (paper Eqs. 12-17).

$\Gamma_{ij} = \sum_I (\partial_i \tilde h_I | \partial_j \tilde h_I)$ is computed as
$\Re \sum_k \partial_i \hat h_k^* \partial_j \hat h_k$ over the whitened strains of every
detector (`jaxsiren.gw.network.whitened_strain`), with the Jacobian from ``jax.jacfwd``
(few real inputs, thousands of complex outputs) and ``vmap`` outside it; the batch runs
in chunks under ``lax.map`` so memory stays bounded. No derivative is written by hand.

Parameters (`wrt`, any subset in any order): ``tc`` [s], ``phic`` [rad], ``mc`` [Msun]
or ``ln_mc``, ``eta``, ``theta``, ``phi``, ``psi`` [rad], ``v`` or ``iota`` [rad],
``dl`` [Mpc] or ``ln_dl``; and the aligned spins ``chi1``, ``chi2`` and tidal
deformabilities ``lambda1``, ``lambda2`` where the network's waveform reads them
(`waveform_parameters`).
"""

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from jaxsiren._checks import check_range, is_concrete, require_x64
from jaxsiren._chunks import DEFAULT_CHUNK, as_input, broadcast_flat, map_chunks, to_device
from jaxsiren._compile import jit
from jaxsiren.gw.approximants import WAVEFORMS, approximant
from jaxsiren.gw.network import Network, detectors_by_vmap, map_events, whitened_strain
from jaxsiren.gw.waveform import (
    PARAMETER_NAMES,
    PHASE_FREE_FIELDS,
    SPIN_TIDE_NAMES,
    SourceParams,
)

# name -> (field of SourceParams, map from the parameter to the field, and back)
_PARAMETERS = {
    "tc": ("tc", None),
    "phic": ("phic", None),
    "mc": ("mc", None),
    "ln_mc": ("mc", (jnp.log, jnp.exp)),
    "eta": ("eta", None),
    "theta": ("theta", None),
    "phi": ("phi", None),
    "psi": ("psi", None),
    "v": ("v", None),
    "iota": ("v", (jnp.arccos, jnp.cos)),
    "dl": ("dl", None),
    "ln_dl": ("dl", (jnp.log, jnp.exp)),
    **{name: (name, None) for name in SPIN_TIDE_NAMES},
}
ALL_PARAMETERS = PARAMETER_NAMES
PAPER_PARAMETERS = ("dl", "v")


def waveform_parameters(net: Network) -> tuple[str, ...]:
    """The full parameter set of the network's waveform: the paper's nine, then the spins
    and tides it reads (TaylorF2: the nine; IMRPhenomD_NRTidalv2: thirteen)."""
    return ALL_PARAMETERS + approximant(net.waveform).reads


def check_wrt_for(net: Network, wrt: tuple[str, ...]) -> tuple[str, ...]:
    """`wrt` checked (`_check_wrt`) and against what the network's waveform reads."""
    wrt = _check_wrt(wrt)
    model = approximant(net.waveform)
    unread = [p for p in wrt if p in SPIN_TIDE_NAMES and p not in model.reads]
    if unread:
        readers = sorted(n for n, m in WAVEFORMS.items() if set(unread) <= set(m.reads))
        raise ValueError(
            f"waveform {net.waveform!r} does not depend on {unread}: their Fisher entries would be 0;"
            f" waveforms that do: {readers}"
        )
    return wrt


def _check_wrt(wrt: tuple[str, ...]) -> tuple[str, ...]:
    wrt = tuple(wrt)
    unknown = [p for p in wrt if p not in _PARAMETERS]
    if unknown:
        raise ValueError(f"unknown Fisher parameter(s) {unknown}; choose from {sorted(_PARAMETERS)}")
    fields = [_PARAMETERS[p][0] for p in wrt]
    if len(set(fields)) != len(fields):
        raise ValueError(f"wrt names one physical parameter twice: {wrt}")
    if not wrt:
        raise ValueError("wrt must name at least one parameter")
    return wrt


def parameter_values(ev: SourceParams, wrt: tuple[str, ...]) -> Float[Array, "*n k"]:
    """The values of the `wrt` parameters of `ev`, stacked on the last axis."""
    out = []
    for name in wrt:
        field, maps = _PARAMETERS[name]
        x = getattr(ev, field)
        # A spin or tide not given (None) is 0, shaped as the events' distances.
        x = jnp.zeros_like(jnp.asarray(ev.dl)) if x is None else jnp.asarray(x)
        out.append(maps[0](x) if maps else x)
    return jnp.stack(out, axis=-1)


def with_parameters(ev: SourceParams, wrt: tuple[str, ...], values) -> SourceParams:
    """`ev` with the `wrt` parameters replaced by `values` (last axis)."""
    for i, name in enumerate(wrt):
        field, maps = _PARAMETERS[name]
        x = values[..., i]
        x = maps[1](x) if maps else x
        if getattr(ev, field) is None:  # a spin or tide not given: a None node, no leaf to replace
            ev = dataclasses.replace(ev, **{field: x})
        else:
            ev = eqx.tree_at(lambda e, f=field: getattr(e, f), ev, x)
    return ev


def needs_phase(wrt: tuple[str, ...]) -> bool:
    """Whether the Fisher matrix over `wrt` needs the strain's phase.

    Over parameters the phase Phi_I(f) does not depend on (`PHASE_FREE_FIELDS`: d_L, v,
    psi and their reparametrisations), every derivative of h = |h| e^{i Phi} is
    e^{i Phi} times that of the envelope, so Re(d_i h^* d_j h) is the envelope's.
    """
    return not all(_PARAMETERS[p][0] in PHASE_FREE_FIELDS for p in wrt)


def event_fisher(
    ev: SourceParams,
    net: Network,
    wrt: tuple[str, ...],
    earth_rotation: bool = True,
    vmap_detectors: bool = False,
    per_detector: bool = False,
):
    """The (k, k) Fisher matrix of one event (scalar fields) over `wrt`: pure, for vmap/grad.

    `vmap_detectors`: see `jaxsiren.gw.network.whitened_strain` (same result to rounding).
    When no parameter of `wrt` moves the phase (the paper's (d_L, v), and psi), the
    Jacobian is that of the strain envelope (`needs_phase`): the unimodular phase factor
    cancels in every entry, exactly. ``per_detector=True``: (n_det, k, k), one matrix per
    detector, which sum to the network's (what a duty cycle's on/off states need).
    """
    phase = needs_phase(wrt)

    def strains(theta):
        ev_theta = with_parameters(ev, wrt, theta)
        return whitened_strain(ev_theta, net, earth_rotation, vmap_detectors, phase)

    jac = jax.jacfwd(strains)(parameter_values(ev, wrt))  # complex (n_det, n_freq, k)
    if per_detector:
        fim = jnp.real(jnp.einsum("dfi,dfj->dij", jnp.conj(jac), jac))
    else:
        jac = jac.reshape(-1, jac.shape[-1])
        fim = jnp.real(jnp.einsum("fi,fj->ij", jnp.conj(jac), jac))
    # Symmetric by construction (the einsum rounds F_ij and F_ji apart, ~1e-12 relative).
    return 0.5 * (fim + jnp.swapaxes(fim, -1, -2))


def _fisher_chunk(ev, shared):
    net, wrt, earth_rotation, per_detector = shared
    by_vmap = detectors_by_vmap(ev)
    return jax.vmap(lambda e: event_fisher(e, net, wrt, earth_rotation, by_vmap, per_detector))(ev)


def fisher_matrix(
    ev: SourceParams,
    net: Network,
    wrt: tuple[str, ...] = PAPER_PARAMETERS,
    *,
    earth_rotation: bool = True,
    per_detector: bool = False,
    chunk_size: int = DEFAULT_CHUNK,
    devices=None,
) -> Float[Array, "*n k k"] | Float[Array, "*n n_det k k"]:
    """Network Fisher matrices of every event over `wrt`, shape ``ev.shape + (k, k)``.

    The default is the paper's (d_L [Mpc], v) block. ``earth_rotation=False`` holds the
    detectors at their orientation at t_c (the paper's simplified regime). Events run
    through one compiled program of `chunk_size` events (peak memory ~ chunk * n_det *
    n_freq * k complex numbers), reused for any batch size and any detector angles.
    Concrete inputs are validated first. `devices` (default: every device JAX sees; see
    `jaxsiren._chunks.event_mesh`) shards the events over devices; the result is the same
    on any number of them and stays sharded over the event axis. ``per_detector=True``
    gives each detector's matrix, shape ``ev.shape + (n_det, k, k)``, at the same cost.
    """
    wrt = check_wrt_for(net, wrt)
    shared = (net, wrt, bool(earth_rotation), bool(per_detector))
    fim, shape, mesh = map_events("jaxsiren.fisher_matrix", _fisher_chunk, ev, shared, chunk_size, devices)
    k = len(wrt)
    return to_device(fim.reshape(*shape, *((net.n_det,) if per_detector else ()), k, k), mesh)


def polarisation_fisher(plus, cross, dl, v) -> Float[Array, "*n 2 2"]:
    """The paper's (d_L, v) Fisher block of sources at any inclination, from their plus and
    cross SNR^2 (`jaxsiren.gw.network.polarisation_snr2`, at the sources' own d_L [Mpc]).

    The whitened envelope of a source is (d_L0/d_L) [(1+v^2) p + 2 i v x] over detectors
    and frequencies, with real vectors p and x (|p|^2 = plus, |x|^2 = cross, Earth
    rotation included), and its Fisher matrix is the Gram matrix Re(J^H J) of the Jacobian
    in (d_L, v). With g = (d_L0/d_L) [1+v^2, 2v], J = p dg_1 + i x dg_2, and since
    Re(i p.x) = 0 that is dg^T diag(|p|^2, |x|^2) dg: the Jacobian dg of the two real
    amplitudes, by `jax.jacfwd` as for the full strain, gives the same matrix (tested
    against `fisher_matrix` to 1e-12). One pass over the sources' strains serves every
    inclination (`jaxsiren.analysis.rates.joint_rates` draws one per jet and instrument).
    """
    require_x64("jaxsiren.polarisation_fisher")
    for name, x, lo, lo_open in (("plus", plus, 0.0, False), ("cross", cross, 0.0, False),
                                 ("dl [Mpc]", dl, 0.0, True)):  # fmt: skip
        check_range(name, x, lo, jnp.inf, lo_open=lo_open, hi_open=True)
    check_range("v = cos(iota)", v, -1.0, 1.0)
    flat, shape = broadcast_flat([plus, cross, dl, v], [0, 0, 0, 0])
    fim = map_chunks(_polarisation_fisher_chunk, tuple(flat), (), POLARISATION_CHUNK)
    return to_device(fim.reshape(*shape, 2, 2), None)


POLARISATION_CHUNK = 4096
"""Sources per compiled chunk of `polarisation_fisher` (a few numbers each): one program
for any number of sources."""


def _polarisation_fisher_chunk(values, _):
    def one(p2, x2, d0, v0):
        def amplitudes(theta):
            d, u = theta
            return (d0 / d) * jnp.stack([1.0 + u**2, 2.0 * u])

        jac = jax.jacfwd(amplitudes)(jnp.stack([d0, v0]))  # (plus, cross) x (d_L, v)
        fim = jac.T @ (jnp.stack([p2, x2])[:, None] * jac)
        return 0.5 * (fim + fim.T)

    return jax.vmap(one)(*values)


class Inverse(eqx.Module):
    """Covariance from a Fisher matrix, with the inversion's own error."""

    cov: Float[Array, "*n k k"]
    rel_error: Float[Array, "*n"]
    """max |F C - I| after Jacobi scaling: how far the inversion can be trusted."""


def invert_fisher(fim: Float[Array, "*n k k"]) -> Inverse:
    """Invert Fisher matrices after Jacobi (unit-diagonal) scaling, by Cholesky.

    Entries of GW Fisher matrices span ~20 orders of magnitude; scaling first keeps the
    condition number meaningful. Singular or indefinite matrices give NaN in `cov` and
    `rel_error`; check `rel_error` (e.g. < 1e-6) before using the result.
    """
    require_x64("jaxsiren.invert_fisher")
    return _invert_fisher(jnp.asarray(fim))


@jit
def _invert_fisher(fim) -> Inverse:
    # One compiled program (per shape), not a dozen eager operations per call.
    d = jnp.sqrt(jnp.diagonal(fim, axis1=-2, axis2=-1))
    scaled = fim / (d[..., :, None] * d[..., None, :])
    eye = jnp.eye(fim.shape[-1])
    chol = jnp.linalg.cholesky(scaled)
    inv_scaled = jax.scipy.linalg.cho_solve((chol, True), jnp.broadcast_to(eye, scaled.shape))
    err = jnp.max(jnp.abs(scaled @ inv_scaled - eye), axis=(-2, -1))
    return Inverse(cov=inv_scaled / (d[..., :, None] * d[..., None, :]), rel_error=err)


class MarginalFisher(eqx.Module):
    """A Fisher matrix marginalised onto some parameters, with how far to trust it."""

    fim: Float[Array, "*n k k"]
    """Schur complement onto `keep` (in its order)."""
    keep: tuple[str, ...] = eqx.field(static=True)
    rel_error: Float[Array, "*n"]
    """max |A A^+ - I| of the Jacobi-scaled nuisance block A (0 when exactly invertible)."""
    condition: Float[Array, "*n"]
    """Condition number of the Jacobi-scaled nuisance block."""
    ill_conditioned: Array
    """True where a degeneracy among the nuisance parameters reaches the kept ones: the
    kept block would move by more than `MAX_SENSITIVITY` of its diagonal if each nuisance
    eigenvalue were off by `FISHER_ROUNDOFF` of the largest (`sensitivity`). A degeneracy
    the kept parameters do not see (psi-phi_c near face-on, for (d_L, v)) is not flagged,
    however large the condition number."""
    sensitivity: Float[Array, "*n"]
    """max |delta F_marg_ij| / sqrt(F_marg_ii F_marg_jj) under that perturbation (0 where
    there is no information at all: the result is 0, which nothing trusts)."""


MAX_CONDITION = 1e12
"""Kept for reference in `condition`: the old flag (condition > 1e12) fired for 97% of
configuration B's events, on the harmless psi-phi_c degeneracy."""
FISHER_ROUNDOFF = 1e-15
"""Error assumed on a Jacobi-scaled nuisance eigenvalue, relative to the largest. Measured:
the marginal F_dd of 100 configuration-B events (sky known) computed with the parameters
in two orders differs by 2e4x less (median) than this first-order estimate gives at 1e-12,
an effective round-off of ~5e-17; 1e-15 keeps a 20x margin."""
MAX_SENSITIVITY = 1e-3
"""A kept entry that may move by 0.1% moves sigma_dL by ~0.05%: beyond it, flagged."""


def marginal_fisher(
    fim: Float[Array, "*n k k"],
    wrt: tuple[str, ...],
    keep: tuple[str, ...] = PAPER_PARAMETERS,
    prior: dict[str, float] | None = None,
) -> MarginalFisher:
    r"""Marginalise a Fisher matrix over the parameters of `wrt` not in `keep`.

    $F_{marg} = F_{kk} - F_{kn} (F_{nn} + P)^{-1} F_{nk}$, the Schur complement, after adding
    Gaussian priors $P = \mathrm{diag}(1/\sigma_j^2)$ on the nuisance parameters: `prior`
    maps a parameter name to its prior width in that parameter's units (e.g. ``{"tc":
    0.01}`` for a GRB trigger time known to 10 ms). A width of 0 means known exactly (the
    parameter is held fixed: the paper's assumption for all of them); inf or absent means no
    prior. The result plugs into `jaxsiren.distance_error` unchanged.

    The nuisance block is inverted after Jacobi scaling by eigendecomposition, its
    eigenvalues below 1e-14 of the largest dropped (a pseudo-inverse), so the result is
    finite for any input; `ill_conditioned` flags where that mattered.
    """
    require_x64("jaxsiren.marginal_fisher")
    if is_concrete(fim) and not np.all(np.isfinite(np.asarray(fim))):
        raise ValueError("fim must be finite: a Fisher matrix has no inf or NaN entry")
    wrt, keep = tuple(wrt), tuple(keep)
    missing = [p for p in keep if p not in wrt]
    if missing or not keep:
        raise ValueError(f"keep must name parameters of wrt {wrt}; not there: {missing or keep}")
    prior = dict(prior or {})
    bad = [p for p in prior if p not in wrt or p in keep]
    if bad:
        raise ValueError(f"prior names {bad}, which are not nuisance parameters of wrt {wrt}")
    for p, s in prior.items():
        if not s >= 0:
            raise ValueError(f"prior width of {p} must be >= 0 (0: known exactly; inf: free), got {s!r}")
    free = [p for p in wrt if p not in keep and prior.get(p, jnp.inf) > 0]
    ik = tuple(wrt.index(p) for p in keep)
    if not free:
        fim = jnp.asarray(fim)
        f_kk = fim[..., jnp.asarray(ik)[:, None], jnp.asarray(ik)[None, :]]
        zeros = jnp.zeros(fim.shape[:-2])
        return MarginalFisher(f_kk, keep, zeros, jnp.ones(fim.shape[:-2]), zeros.astype(bool), zeros)
    inn = tuple(wrt.index(p) for p in free)
    # One array input, so a new width is not a new program (widths are concrete: checked above).
    widths = [prior.get(p, np.inf) for p in free]
    precision = np.array([1.0 / w**2 if np.isfinite(w) else 0.0 for w in widths], dtype=float)
    # A host array goes in as it is (no copy program per shape).
    schur, rel_error, condition, sensitivity = _schur_complement(as_input(fim), ik, inn, precision)
    return MarginalFisher(schur, keep, rel_error, condition, sensitivity > MAX_SENSITIVITY, sensitivity)


@jit
def _schur_complement(fim, ik, inn, precision):
    """(Schur complement onto indices `ik`, rel_error, condition, sensitivity) with the
    nuisance block `inn` (+ diag(precision)) pseudo-inverted after Jacobi scaling: one
    compiled program."""
    fim = jnp.asarray(fim)
    ik, inn = jnp.asarray(ik), jnp.asarray(inn)
    f_kk = fim[..., ik[:, None], ik[None, :]]
    a = fim[..., inn[:, None], inn[None, :]] + jnp.diag(precision)
    b = fim[..., ik[:, None], inn[None, :]]
    diag = jnp.diagonal(a, axis1=-2, axis2=-1)
    # A parameter without information (diagonal 0: its row is 0 too) is scaled by 1, not
    # by sqrt(0), whose derivative would make the gradient NaN.
    d = jnp.sqrt(jnp.where(diag > 1e-300, diag, 1.0))
    scaled = a / (d[..., :, None] * d[..., None, :])
    # An event with no information at all (every detector off, or no signal) would hand
    # eigh a zero matrix, whose degenerate eigenvalues make its gradient NaN even where
    # nothing is used: give it distinct eigenvalues instead; its Schur complement is f_kk = 0.
    empty = jnp.all(diag <= 1e-300, axis=-1)[..., None, None]
    scaled = jnp.where(empty, jnp.diag(1.0 + jnp.arange(inn.shape[0], dtype=float)), scaled)
    lam, vec = jnp.linalg.eigh(scaled)
    top = jnp.max(jnp.abs(lam), axis=-1, keepdims=True)
    ok = lam > 1e-14 * top
    inv_lam = jnp.where(ok, 1.0 / jnp.where(ok, lam, 1.0), 0.0)
    inv_scaled = jnp.einsum("...ij,...j,...kj->...ik", vec, inv_lam, vec)
    eye = jnp.eye(inn.shape[0])
    rel_error = jnp.max(jnp.abs(scaled @ inv_scaled - eye), axis=(-2, -1))
    condition = top[..., 0] / jnp.maximum(jnp.min(jnp.abs(lam), axis=-1), 1e-300 * top[..., 0])
    bs = b / d[..., None, :]
    schur = f_kk - jnp.where(empty, 0.0, bs @ inv_scaled @ jnp.swapaxes(bs, -1, -2))
    schur = 0.5 * (schur + jnp.swapaxes(schur, -1, -2))
    # First order: eigenvalue j off by eps moves the Schur complement by c_j c_j^T eps /
    # lam_j^2, c_j = bs e_j the kept parameters' coupling to eigendirection j (a dropped
    # direction counted at the cut-off). For a positive semi-definite matrix c_j^2 <=
    # lam_j F_kk, so only directions both nearly degenerate and coupled reach the flag.
    c = jnp.einsum("...ki,...ij->...kj", bs, vec)
    lam_eff = jnp.maximum(jnp.abs(lam), 1e-14 * top)
    delta = jnp.einsum("...kj,...lj,...j->...kl", c, c, FISHER_ROUNDOFF * top / lam_eff**2)
    d_kk = jnp.abs(jnp.diagonal(schur, axis1=-2, axis2=-1))
    scale = jnp.sqrt(d_kk[..., :, None] * d_kk[..., None, :])
    ratio = jnp.abs(delta) / jnp.where(scale > 0.0, scale, 1.0)
    ratio = jnp.where(scale > 0.0, ratio, jnp.where(jnp.abs(delta) > 0.0, jnp.inf, 0.0))
    sensitivity = jnp.where(empty[..., 0, 0], 0.0, jnp.max(ratio, axis=(-2, -1)))
    return schur, rel_error, condition, jax.lax.stop_gradient(sensitivity)
