r"""The zero-noise GW likelihood of one event, every parameter free: where the Fisher
matrix is its quadratic approximation, this is the thing itself.

$\ln L(\theta) = -\tfrac12 \sum_I \|h_I(\theta) - h_I(\theta_0)\|^2$, with
$\langle a|b\rangle = 4\,{\rm Re}\int a^* b / S_I\, df$ over the band of the Fisher matrix
(f_lower to 2 f_LSO of the true source, held fixed) and the network's detectors, noise
curves and Earth rotation.

Away from the Fisher ellipse the integrand oscillates: $h(\theta)$ and $h(\theta_0)$
dephase by many radians across the band, which the Fisher matrix's few-node product rule
cannot resolve. `dense_log_likelihood` sums on `DENSE_NODES` geometric nodes per detector
(the reference); `log_likelihood` uses relative binning (Zackay, Dai & Venumadhav 2018,
arXiv:1806.08792; Cornish 2021, arXiv:2109.02728): $r(f) = h(\theta)/h(\theta_0)$ is
smooth, so on each bin it is linear and the inner products reduce to summary data of the
fiducial (`heterodyne`), with $h(\theta)$ needed only at the bins' edges. The bins take
equal steps of the phase bound of Zackay et al. Eq. (10): $\delta\Psi(f) = 2\pi
\sum_\alpha {\rm sgn}(\alpha) (f / f_\alpha)^\alpha$, $\alpha \in \{-5/3, -2/3, 1, 5/3,
7/3\}$, $f_\alpha$ the band's lower end for $\alpha < 0$ and its upper end otherwise.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from jaxsiren.gw.approximants import approximant
from jaxsiren.gw.fisher import ALL_PARAMETERS, with_parameters
from jaxsiren.gw.network import Network
from jaxsiren.gw.psd import inverse_asd
from jaxsiren.gw.waveform import SourceParams

DENSE_NODES = 2**15
"""Geometric nodes per detector of the dense reference (trapezoidal in f)."""
N_BINS = 192
"""Relative-binning bins per detector band: ln L within the Fisher ellipse's 5 sigma
to 0.02 of the dense sum (tests/test_likelihood.py)."""
_ALPHAS = (-5.0 / 3.0, -2.0 / 3.0, 1.0, 5.0 / 3.0, 7.0 / 3.0)


class Heterodyne(eqx.Module):
    """Relative-binning summary data of one event's zero-noise data on a network."""

    edges: Float[Array, "n_det n_edge"]
    """Bin edges [Hz] of each detector's band."""
    h0: Array
    """The fiducial (true) strains at the edges, complex (n_det, n_edge) [1/Hz]."""
    a0: Array
    """4 sum d^* h0 / S df per bin, complex (n_det, n_bin); a1 the same times (f - f_c)."""
    a1: Array
    b0: Float[Array, "n_det n_bin"]
    """4 sum |h0|^2 / S df per bin; b1, b2 times (f - f_c) and (f - f_c)^2."""
    b1: Float[Array, "n_det n_bin"]
    b2: Float[Array, "n_det n_bin"]
    dd: Float[Array, ""]
    """<d|d>: the data's SNR^2."""


def _band(net: Network, ev0: SourceParams, k: int):
    """(f_lo, f_hi) [Hz] of detector k: the network's f_lower (or the curve's start) to
    the waveform's last frequency for the true source (or the curve's end)."""
    noise = net.detectors[k].noise
    f_lo = jnp.maximum(net.f_low, jnp.exp(noise.log_f[0]))
    f_hi = jnp.minimum(approximant(net.waveform).f_upper(ev0), jnp.exp(noise.log_f[-1]))
    return f_lo, f_hi


def _dense_grid(net: Network, ev0: SourceParams, k: int, n: int = DENSE_NODES):
    """Nodes f [Hz] and weights 4 df / S(f) (trapezoidal, noise_scale applied) of detector k."""
    f_lo, f_hi = _band(net, ev0, k)
    f = jnp.geomspace(f_lo, f_hi, n)
    df = jnp.diff(f)
    w = jnp.zeros(n).at[:-1].add(0.5 * df).at[1:].add(0.5 * df)
    det = net.detectors[k]
    return f, 4.0 * w * (inverse_asd(det.noise, f) / det.noise_scale) ** 2


def _edges(f_lo, f_hi, n_bins: int):
    """Bin edges at equal steps of Zackay et al.'s phase bound between f_lo and f_hi."""
    f = jnp.geomspace(f_lo, f_hi, 8 * n_bins * 16)
    psi = sum(np.sign(a) * (f / (f_lo if a < 0 else f_hi)) ** a for a in _ALPHAS)
    targets = jnp.linspace(psi[0], psi[-1], n_bins + 1)
    e = jnp.interp(targets, psi, f)
    return e.at[0].set(f_lo).at[-1].set(f_hi)


def heterodyne(
    ev0: SourceParams, net: Network, n_bins: int = N_BINS, earth_rotation: bool = True
) -> Heterodyne:
    """Summary data of the zero-noise data d = h(ev0) for relative binning, from the dense
    grid: each bin's sums of d^* h0 and |h0|^2 times 1, (f - f_c), (f - f_c)^2."""
    strain = approximant(net.waveform).strain
    rows = []
    for k, det in enumerate(net.detectors):
        f, w = _dense_grid(net, ev0, k)
        h0 = strain(ev0, det, f, earth_rotation)
        edges = _edges(*_band(net, ev0, k), n_bins)
        b = jnp.clip(jnp.searchsorted(edges, f, side="right") - 1, 0, n_bins - 1)
        fc = 0.5 * (edges[1:] + edges[:-1])
        x = f - fc[b]
        p = w * jnp.abs(h0) ** 2
        sums = [jax.ops.segment_sum(p * x**j, b, n_bins) for j in range(3)]
        rows.append((edges, strain(ev0, det, edges, earth_rotation), sums, jnp.sum(p)))
    edges = jnp.stack([r[0] for r in rows])
    h0 = jnp.stack([r[1] for r in rows])
    b0, b1, b2 = (jnp.stack([r[2][j] for r in rows]) for j in range(3))
    # Zero noise: d = h0, so d^* h0 = |h0|^2.
    return Heterodyne(edges, h0, b0.astype(complex), b1.astype(complex), b0, b1, b2, sum(r[3] for r in rows))


def log_likelihood(
    x: Float[Array, " k"],
    ev0: SourceParams,
    net: Network,
    het: Heterodyne,
    wrt: tuple[str, ...] = ALL_PARAMETERS,
    earth_rotation: bool = True,
) -> Float[Array, ""]:
    """ln L of the parameters `x` (over `wrt`, the rest at `ev0`) by relative binning:
    <d|h> - <h|h>/2 - <d|d>/2 with r = h/h0 linear on each bin."""
    strain = approximant(net.waveform).strain
    ev = with_parameters(ev0, wrt, x)
    d_h, h_h = 0.0, 0.0
    for k, det in enumerate(net.detectors):
        r = strain(ev, det, het.edges[k], earth_rotation) / het.h0[k]
        r0 = 0.5 * (r[1:] + r[:-1])
        r1 = (r[1:] - r[:-1]) / jnp.diff(het.edges[k])
        d_h = d_h + jnp.sum(jnp.real(het.a0[k] * r0 + het.a1[k] * r1))
        cross = jnp.real(jnp.conj(r0) * r1)
        h_h = h_h + jnp.sum(het.b0[k] * _abs2(r0) + 2.0 * het.b1[k] * cross + het.b2[k] * _abs2(r1))
    return d_h - 0.5 * h_h - 0.5 * het.dd


def _abs2(z):
    """|z|^2 as re^2 + im^2: differentiable at z = 0, where jnp.abs is not."""
    return z.real**2 + z.imag**2


def dense_log_likelihood(
    x: Float[Array, " k"],
    ev0: SourceParams,
    net: Network,
    wrt: tuple[str, ...] = ALL_PARAMETERS,
    earth_rotation: bool = True,
    n: int = DENSE_NODES,
) -> Float[Array, ""]:
    """ln L = -||h(x) - h(ev0)||^2 / 2 summed on `n` geometric nodes per detector."""
    strain = approximant(net.waveform).strain
    ev = with_parameters(ev0, wrt, x)
    total = 0.0
    for k, det in enumerate(net.detectors):
        f, w = _dense_grid(net, ev0, k, n)
        diff = strain(ev, det, f, earth_rotation) - strain(ev0, det, f, earth_rotation)
        total = total + jnp.sum(w * _abs2(diff))
    return -0.5 * total


__all__ = ["DENSE_NODES", "N_BINS", "Heterodyne", "dense_log_likelihood", "heterodyne", "log_likelihood"]
