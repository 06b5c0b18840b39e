r"""A network of interferometers, its frequency grid, whitened strains, SNR (paper Eqs. 13-16).

Inner product $(a|b)_I = 4\,\Re\int_{f_{lo}}^{f_{hi}} a^* b / S_{n,I}\, df$ from
$f_{lo} = \max(f_{lower}, f_{min,I})$ to $f_{hi} = \min(f_{upper}, f_{max,I})$, with
$f_{lower} = 1$ Hz and $f_{upper}$ the network's waveform's last frequency: the paper's
$2 f_{LSO} = 1/(6^{3/2}\pi M)$ for TaylorF2 (M redshifted total mass), ripple's cut at
Mf = 0.2 or 0.3 for the IMR models (`jaxsiren.gw.approximants`).

Quadrature (chosen by the convergence study ``benchmarks/bench_snr_convergence.py``):

* ``rule="product"`` (default): one grid of nodes uniform in ln f per detector, shared by
  all events, with weights that integrate the tabulated 1/S_n exactly against linear
  interpolation of the smooth rest of the integrand, and an exact partial cell at each
  event's f_upper (`jaxsiren.gw.psd.ProductGrid`). The ET-D curve has spikes one table cell
  wide, which this resolves at any node count.
* ``rule="simpson"``: nodes mapped onto each event's own band, composite Simpson in ln f;
  converges slowly on spiky curves, kept for comparison.

Everything is expressed through the *whitened* strain $\hat h_k = h(f_k)\sqrt{4 w_k / S_n(f_k)}$
($w_k$ the quadrature weights in Hz): then $\rho_I^2 = \sum_k |\hat h_k|^2$ and Fisher matrices
are $\Re \sum_k \partial\hat h_k^* \partial\hat h_k$, every number staying O(SNR).
"""

import functools
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from jaxsiren._checks import is_concrete, require_x64
from jaxsiren._chunks import DEFAULT_CHUNK, broadcast_flat, event_mesh, map_chunks, to_device
from jaxsiren.gw.approximants import DEFAULT_WAVEFORM, approximant, project
from jaxsiren.gw.detectors import Detector, cosmic_explorer, et_2l, et_triangle, site_detectors
from jaxsiren.gw.psd import ProductGrid, inverse_asd, product_grid, product_weights, stack_grids
from jaxsiren.gw.waveform import SOURCE_FIELDS, SourceParams

RULES = ("product", "simpson")

# Nodes per detector: see the convergence table in benchmarks/README.md (SNR error for
# BNS at z = 0.01..10, Earth rotation on, against a 10^5-node reference).
DEFAULT_N_FREQ = 201
# Top of the product grid [Hz]: covers 2 f_LSO of every detector-frame total mass above
# 1.07 Msun; lighter systems are integrated up to this frequency only.
DEFAULT_F_GRID_MAX = 4096.0


class Network(eqx.Module):
    """Interferometers observed together, with the frequency grid of their inner products."""

    detectors: tuple[Detector, ...]
    grids: ProductGrid | None
    """The product-integration grid of each noise curve in the network, stacked (leading
    axis: curve; `jaxsiren.gw.psd.stack_grids`); None for rule="simpson"."""
    f_low: float
    """Lower limit of the inner products [Hz], >= f_lower: a float leaf (a design knob,
    differentiable). The integral starts there exactly, inside the grid laid from f_lower."""
    name: str = eqx.field(static=True)
    f_lower: float = eqx.field(static=True)
    """Start of the frequency grid [Hz] (the paper's f_lower; the default f_low)."""
    n_freq: int = eqx.field(static=True)
    """Quadrature nodes per detector (and event)."""
    rule: str = eqx.field(static=True)
    grid_of: tuple[int, ...] = eqx.field(static=True)
    """Per detector, the row of its noise curve's grid in `grids` (ET's three share one)."""
    waveform: str = eqx.field(static=True)
    """The waveform model of its signals (`jaxsiren.gw.approximants.WAVEFORMS`)."""

    def __init__(
        self,
        detectors: tuple[Detector, ...],
        name: str = "custom",
        *,
        f_lower: float = 1.0,
        n_freq: int = DEFAULT_N_FREQ,
        rule: str = "product",
        f_grid_max: float = DEFAULT_F_GRID_MAX,
        waveform: str = DEFAULT_WAVEFORM,
    ):
        approximant(waveform)  # an unknown name fails here, listing the known ones
        if not detectors:
            raise ValueError("a network needs at least one detector")
        if rule not in RULES:
            raise ValueError(f"rule must be one of {RULES}, got {rule!r}")
        if n_freq < 3 or n_freq % 2 == 0:
            raise ValueError(f"n_freq must be odd and >= 3, got {n_freq}")
        if not f_lower > 0:
            raise ValueError(f"f_lower [Hz] must be > 0, got {f_lower}")
        self.detectors = tuple(detectors)
        self.name, self.f_lower, self.n_freq, self.rule = name, float(f_lower), int(n_freq), rule
        self.f_low = float(f_lower)
        self.waveform = waveform
        curves: dict[int, int] = {}  # id of a noise curve -> its row in the stacked grids
        self.grid_of = tuple(curves.setdefault(id(d.noise), len(curves)) for d in self.detectors)
        if rule == "product":
            first = {row: d for d, row in zip(self.detectors, self.grid_of, strict=True)}
            u_lo, u_hi = math.log(f_lower), math.log(f_grid_max)
            self.grids = stack_grids(
                product_grid(first[row].noise, u_lo, u_hi, n_freq) for row in range(len(curves))
            )
        else:
            self.grids = None

    @property
    def n_det(self) -> int:
        return len(self.detectors)


def _two_ce() -> tuple[Detector, ...]:
    return (cosmic_explorer("USA"), cosmic_explorer("AUS"))


def _sites(*names: str) -> tuple[Detector, ...]:
    return sum((site_detectors(n) for n in names), ())


NETWORKS = {
    # The paper's two networks (Table 1).
    "ET": lambda: et_triangle(),
    "ET+CE": lambda: et_triangle() + _two_ce(),
    # ET as two 15 km L's at Sardinia and Meuse-Rhine, aligned or at 45 deg (`et_2l`).
    "ET-2L": lambda: et_2l(0.0),
    "ET-2L-45": lambda: et_2l(45.0),
    "ET-2L+CE": lambda: et_2l(0.0) + _two_ce(),
    "ET-2L-45+CE": lambda: et_2l(45.0) + _two_ce(),
    # A 10 km xylophone triangle at each ET candidate site.
    "ET-Sardinia": lambda: site_detectors("ET-Sardinia", name="ET"),
    "ET-Meuse-Rhine": lambda: site_detectors("ET-Meuse-Rhine", name="ET"),
    "ET-Sardinia+CE": lambda: site_detectors("ET-Sardinia", name="ET") + _two_ce(),
    "ET-Meuse-Rhine+CE": lambda: site_detectors("ET-Meuse-Rhine", name="ET") + _two_ce(),
    # The 2G network at A+ / V+ / K+ sensitivity.
    "HLVKI+": lambda: _sites("LIGO-Hanford", "LIGO-Livingston", "Virgo", "KAGRA", "LIGO-India"),
}
# Network SNR thresholds of the named networks: the paper's 8 for ET alone and 12 for ET+CE
# (Sec. 2.4); ET-like networks take 8, any with CE 12, the 2G network 12.
THRESHOLDS = {name: (12.0 if "CE" in name or name == "HLVKI+" else 8.0) for name in NETWORKS}


def network(spec: str | tuple[Detector, ...], **grid) -> Network:
    """A named network (`NETWORKS`: "ET", "ET+CE", "ET-2L", "ET-2L-45", ...) or one made of
    given detectors (e.g. ``site_detectors("CE-AUS") + et_2l()``).

    `grid` sets f_lower, n_freq, rule, f_grid_max and the waveform (see `Network`).
    """
    if isinstance(spec, str):
        if spec not in NETWORKS:
            raise ValueError(f"unknown network {spec!r}; named networks are {sorted(NETWORKS)}")
        return Network(NETWORKS[spec](), spec, **grid)
    dets = tuple(spec)
    if not all(isinstance(d, Detector) for d in dets):
        raise TypeError("a custom network is a tuple of jaxsiren.Detector")
    return Network(dets, "+".join(d.name for d in dets), **grid)


@functools.cache
def _simpson_unit(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Nodes in [0, 1] and weights of the composite Simpson rule (n odd)."""
    s = np.linspace(0.0, 1.0, n)
    w = np.full(n, 1.0 / (n - 1))
    w[1:-1:2] *= 4.0 / 3.0
    w[2:-1:2] *= 2.0 / 3.0
    w[[0, -1]] *= 1.0 / 3.0
    return s, w


def _unit_grid(net: Network, k: int, f_upper):
    """Frequencies f [Hz] and whitening weights sqrt(4 w/S_n) of detector k at noise_scale 1.

    Then sum |h(f) * weight / a|^2 over the nodes is (h|h) up to f_upper for a detector of
    noise_scale a. With the product rule they depend on the noise curve alone, so the
    detectors of one curve share them.
    """
    if net.grids is not None:
        return _product_root(jax.tree.map(lambda x: x[net.grid_of[k]], net.grids), net.f_low, f_upper)
    noise = net.detectors[k].noise
    lo = jnp.maximum(jnp.log(net.f_low), noise.log_f[0])
    width = jnp.maximum(jnp.minimum(jnp.log(f_upper), noise.log_f[-1]) - lo, 0.0)
    s, w = _simpson_unit(net.n_freq)
    f = jnp.exp(lo + width * s)
    return f, 2.0 * jnp.sqrt(f * width * w) * inverse_asd(noise, f)


def _product_root(grid: ProductGrid, f_low, f_upper):
    """Nodes f [Hz] of one detector's product grid and sqrt(4 Omega) f^(7/6) at noise_scale 1."""
    f = jnp.exp(jnp.asarray(grid.u_nodes))
    # The integral from f_low to f_upper is the one from the grid's start to f_upper
    # less the one to f_low (both exact in W, see `product_weights`); at f_low =
    # f_lower the second is exactly zero, and it is zero where f_upper <= f_low. The
    # weights to f_low depend on the network alone, so under vmap they are computed
    # once per batch, not once per event.
    u_low = jnp.maximum(jnp.log(f_low), grid.u_nodes[0])
    u_up = jnp.log(f_upper)
    omega = jnp.where(u_up > u_low, product_weights(grid, u_up) - product_weights(grid, u_low), 0.0)
    # Zero weight outside [f_low, f_upper]: the double where keeps sqrt's derivative
    # there out of the gradient (inf * 0 would be NaN).
    inside = omega > 0.0
    root = jnp.where(inside, jnp.sqrt(jnp.where(inside, omega, 1.0)), 0.0)
    return f, 2.0 * f ** (7.0 / 6.0) * root


# Chunks of at most this many events compute the detectors as one ``vmap``: a smaller
# program, ~35% less compile time. Full 256-event chunks unroll them, which runs ~15%
# faster on the CPU (ET+CE (d_L, v) Fisher). The two agree to rounding (tested). (A
# separate choice from `_chunks.QUICK_BELOW`, which sets the LLVM optimisation level.)
VMAP_DETECTORS_MAX_CHUNK = 128

# The fields of `Detector` that differ between the detectors of a network, in its order.
_GEOMETRY = ("longitude", "latitude", "gamma", "zeta", "noise_scale")


def whitened_strain(
    ev: SourceParams,
    net: Network,
    earth_rotation: bool = True,
    vmap_detectors: bool = False,
    phase: bool = True,
):
    """Whitened strains of one event in every detector, complex (n_det, n_freq).

    The grid follows the event's f_upper but is held fixed under differentiation (the
    derivative of the cut-off is dropped, the usual Fisher convention). With the product
    rule, ``vmap_detectors=True`` computes the detectors as one ``vmap`` over their
    stacked geometry and grids (compiles faster; see `VMAP_DETECTORS_MAX_CHUNK`).
    ``phase=False`` whitens `jaxsiren.gw.waveform.strain_envelope` instead: the same |h|^2
    and the same Fisher matrix over parameters of ``PHASE_FREE_FIELDS``, at half the cost.
    """
    model = approximant(net.waveform)
    f_up = jax.lax.stop_gradient(model.f_upper(ev))
    strain_of = model.strain if phase else model.envelope

    def signal(det, f, pol):
        """The strain in `det` on nodes f: whole, or projected from the waveform's `source`."""
        return strain_of(ev, det, f, earth_rotation) if pol is None else project(ev, det, f, pol)

    def source(f):
        return None if model.source is None else model.source(ev, f, earth_rotation)

    if net.grids is None or not vmap_detectors:
        # Detectors of one noise curve share its product-rule nodes and weights: each
        # distinct grid is computed once per event (its weights are ~70% of a detector's
        # traced program), not once per detector; so is a waveform's `source` on it.
        grids = {}
        rows = []
        for k, det in enumerate(net.detectors):
            key = k if net.grids is None else net.grid_of[k]
            if key not in grids:
                f, weight = _unit_grid(net, k, f_up)
                grids[key] = f, weight, source(f)
            f, weight, pol = grids[key]
            rows.append(weight / det.noise_scale * signal(det, f, pol))
        return jnp.stack(rows)
    first = net.detectors[0]

    def one(grid, pol, geometry):
        lon, lat, gamma, zeta, scale = geometry
        # Only the geometry enters `strain`; the noise enters through `grid`.
        det = Detector(first.name, lon, lat, gamma, zeta, first.noise, scale)
        f, root = _product_root(grid, net.f_low, f_up)
        return root / scale * signal(det, f, pol)

    rows = np.asarray(net.grid_of)
    grids = jax.tree.map(lambda x: x[rows], net.grids)
    # A waveform's source once per distinct grid (vmapped over them), then to each detector.
    pols = None if model.source is None else jax.vmap(source)(jnp.exp(jnp.asarray(net.grids.u_nodes)))
    geometry = tuple(
        jnp.stack([jnp.asarray(getattr(d, a), dtype=float) for d in net.detectors]) for a in _GEOMETRY
    )
    return jax.vmap(one)(grids, jax.tree.map(lambda x: x[rows], pols), geometry)


def detectors_by_vmap(chunk) -> bool:
    """Whether a chunk program of this event batch computes its detectors as one vmap."""
    return jax.tree.leaves(chunk)[0].shape[0] <= VMAP_DETECTORS_MAX_CHUNK


def _snr2_one(ev, net, earth_rotation, vmap_dets=False):
    # |h|^2 does not see the phase factor: the envelope gives the same SNR at half the cost.
    hw = whitened_strain(ev, net, earth_rotation, vmap_dets, phase=False)
    return jnp.sum(hw.real**2 + hw.imag**2, axis=-1)


def _snr2_chunk(ev, shared):
    net, earth_rotation = shared
    by_vmap = detectors_by_vmap(ev)
    return jax.vmap(lambda e: _snr2_one(e, net, earth_rotation, by_vmap))(ev)


def as_batch(ev: SourceParams) -> tuple[SourceParams, tuple[int, ...]]:
    """Broadcast all fields to one shape and flatten it: (event batch of shape (N,), shape).

    Concrete fields become numpy arrays (reshaped on the host), traced ones stay traced.
    """
    given = [k for k in SOURCE_FIELDS if getattr(ev, k) is not None]  # spins and tides may be None
    flat, shape = broadcast_flat([getattr(ev, k) for k in given], [0] * len(given))
    return SourceParams(**dict(zip(given, flat, strict=True))), shape


def map_events(who: str, program, ev: SourceParams, shared, chunk_size: int, devices):
    """`program(chunk, shared)` over the events of `ev` (`jaxsiren._chunks.map_chunks`):
    float64 checked for `who`, concrete inputs validated, fields broadcast and flattened.
    Returns (per-event output with a leading event axis, the events' shape, the mesh)."""
    require_x64(who)
    if all(is_concrete(getattr(ev, k)) for k in ("mc", "eta", "dl", "v")):
        ev.validate()
    flat, shape = as_batch(ev)
    mesh = event_mesh(devices)
    return map_chunks(program, flat, shared, int(chunk_size), mesh), shape, mesh


def snr(
    ev: SourceParams,
    net: Network,
    *,
    per_detector: bool = False,
    earth_rotation: bool = True,
    chunk_size: int = DEFAULT_CHUNK,
    devices=None,
) -> Float[Array, "*n"] | Float[Array, "*n n_det"]:
    """Network SNR rho = sqrt(sum_I rho_I^2) of each event, or (…, n_det) per detector.

    Fields of `ev` broadcast together; the batch runs through one compiled program of
    `chunk_size` events (`jaxsiren._chunks`): memory stays bounded and a new batch size
    or a new detector angle compiles nothing. Concrete inputs are validated. `devices`
    (default: every device JAX sees) shards the events over devices, with the same result
    on any number of them (`jaxsiren._chunks.event_mesh`).
    """
    rho, shape, mesh = map_events(
        "jaxsiren.snr", _snr_chunk, ev, (net, bool(earth_rotation)), chunk_size, devices
    )
    if per_detector:
        return to_device(rho[:, 1:].reshape(*shape, net.n_det), mesh)
    return to_device(rho[:, 0].reshape(shape), mesh)


def _snr_chunk(ev, shared):
    """(network SNR, SNR per detector) of a chunk, (chunk, 1 + n_det)."""
    rho2 = _snr2_chunk(ev, shared)
    return jnp.concatenate([jnp.sqrt(jnp.sum(rho2, axis=-1, keepdims=True)), jnp.sqrt(rho2)], axis=-1)


def polarisation_snr2(
    ev: SourceParams,
    net: Network,
    *,
    earth_rotation: bool = True,
    per_detector: bool = False,
    chunk_size: int = DEFAULT_CHUNK,
    devices=None,
) -> tuple[Float[Array, "*n"], Float[Array, "*n"]]:
    """(P, X) of each event: its network SNR^2 at any inclination v = cos(iota) is
    (1 + v^2)^2 P + 4 v^2 X (the field v of `ev` is not used). ``per_detector=True``:
    each (…, n_det), one pair per detector (they sum to the network's).

    Exact: the whitened envelope is a real amplitude times (1+v^2) F+ + 2 i v Fx with real
    patterns, so |h|^2 has no cross term. P and X are the SNR^2 of the plus and cross parts,
    from the envelope at v = 0 and v = 1 in one program (their patterns and amplitudes are
    one computation), at about the cost of one `snr` pass instead of two. Only for a
    waveform of the (2, +-2) modes alone (``Approximant.dominant_mode``).
    """
    if not approximant(net.waveform).dominant_mode:
        raise ValueError(
            f"polarisation_snr2 needs a waveform of the (2,2) mode alone; {net.waveform!r} has higher"
            " modes, whose |h|^2 is not (1 + v^2)^2 P + 4 v^2 X: call snr at each inclination"
        )
    shared = (net, bool(earth_rotation))
    px, shape, mesh = map_events(
        "jaxsiren.polarisation_snr2", _polarisation_chunk, ev, shared, chunk_size, devices
    )
    if per_detector:
        return tuple(to_device(px[:, k].reshape(*shape, net.n_det), mesh) for k in range(2))
    return tuple(to_device(px[:, k].sum(-1).reshape(shape), mesh) for k in range(2))


def _polarisation_chunk(ev, shared):
    """(P, X) per detector of a chunk, (chunk, 2, n_det): plus part = envelope at v = 0,
    cross = (v=1 - 2 (v=0)) / 2.

    The two inclinations are one ``vmap`` over v: only the polarisation factor sees it, so
    the patterns and amplitudes are traced and computed once (written as two calls, the
    program traced them twice and relied on XLA to merge them: 256 ET+CE events compiled
    in 1.7 instead of 1.4 s and ran in 22 instead of 16 ms)."""
    net, earth_rotation = shared
    by_vmap = detectors_by_vmap(ev)

    def one(e):
        def envelope(v):
            at_v = eqx.tree_at(lambda x: x.v, e, v)
            return whitened_strain(at_v, net, earth_rotation, by_vmap, phase=False)

        plus, both = jax.vmap(envelope)(jnp.array([0.0, 1.0]))
        cross = 0.5 * (both - 2.0 * plus)
        return jnp.stack([jnp.sum(h.real**2 + h.imag**2, axis=-1) for h in (plus, cross)])

    return jax.vmap(one)(ev)
