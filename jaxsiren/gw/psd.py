"""Tabulated detector noise curves: package data, loading, log-log interpolation.

A `NoiseCurve` holds ln f and ln S_n on the tabulated grid. Outside the tabulated range
the detector is blind: S_n = +inf, i.e. zero weight in every inner product (so CE
contributes from 3 Hz although the paper's lower cut-off is 1 Hz). Provenance of the
shipped curves: ``jaxsiren/data/psd/PROVENANCE.md``.
"""

import functools
from importlib import resources
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from jaxsiren._compile import jit_when_concrete

BUILTIN_CURVES = {
    # name: (file, column kind); sources of every table in data/psd/PROVENANCE.md.
    # The paper's two curves (Hild et al. 2011, ET-0000A-18; CE-T2000007 via gwbench):
    "ET-D": ("et_d_asd.txt", "asd"),
    "CE2-40-CBO": ("ce2_40km_cbo_asd.txt", "asd"),
    # ET 2020 xylophone, one 10 km 60-degree interferometer / one 15 km L (ET TDS r=18213):
    "ET-10-XYL": ("et_10km_xylophone_asd.txt", "asd"),
    "ET-15-XYL": ("et_15km_xylophone_asd.txt", "asd"),
    # Cosmic Explorer Horizon Study, compact-binary tuning (CE-T2000017):
    "CE-40": ("ce_40km_asd.txt", "asd"),
    "CE-20": ("ce_20km_asd.txt", "asd"),
    # LIGO A+, Advanced Virgo+, KAGRA+, LIGO Voyager (CE-T2000007 trade-study set), A# (LIGO-T2300041):
    "A+": ("a_plus_asd.txt", "asd"),
    "A#": ("a_sharp_asd.txt", "asd"),
    "V+": ("advirgo_plus_asd.txt", "asd"),
    "K+": ("kagra_plus_asd.txt", "asd"),
    "Voyager-CBO": ("voyager_cbo_asd.txt", "asd"),
}


class NoiseCurve(eqx.Module):
    """One-sided noise power spectral density S_n(f) [1/Hz] tabulated on a log grid."""

    name: str = eqx.field(static=True)
    # numpy (float64) on purpose: converted when a jitted function is called, so a curve
    # built before float64 was switched on is not truncated to float32 for good.
    log_f: np.ndarray
    """ln of the tabulated frequencies [Hz], strictly increasing."""
    log_psd: np.ndarray
    """ln S_n at those frequencies."""

    @property
    def f_min(self) -> float:
        """Lowest tabulated frequency [Hz]."""
        return float(np.exp(self.log_f[0]))

    @property
    def f_max(self) -> float:
        """Highest tabulated frequency [Hz]."""
        return float(np.exp(self.log_f[-1]))


@jit_when_concrete
def log_psd(curve: NoiseCurve, f: Float[ArrayLike, "*f"]) -> Float[Array, "*f"]:
    """ln S_n(f), linear in ln f between nodes, +inf outside the tabulated range."""
    lf = jnp.log(jnp.asarray(f))
    inside = (lf >= curve.log_f[0]) & (lf <= curve.log_f[-1])
    return jnp.where(inside, jnp.interp(lf, curve.log_f, curve.log_psd), jnp.inf)


@jit_when_concrete
def psd(curve: NoiseCurve, f: Float[ArrayLike, "*f"]) -> Float[Array, "*f"]:
    """S_n(f) [1/Hz] by log-log interpolation; +inf outside the tabulated range."""
    return jnp.exp(log_psd(curve, f))


@jit_when_concrete
def asd(curve: NoiseCurve, f: Float[ArrayLike, "*f"]) -> Float[Array, "*f"]:
    """sqrt(S_n(f)) [1/sqrt(Hz)]; +inf outside the tabulated range."""
    return jnp.exp(0.5 * log_psd(curve, f))


@jit_when_concrete
def inverse_asd(curve: NoiseCurve, f: Float[ArrayLike, "*f"]) -> Float[Array, "*f"]:
    """1/sqrt(S_n(f)) [sqrt(Hz)], exactly 0 outside the tabulated range (whitening weight)."""
    return jnp.exp(-0.5 * log_psd(curve, f))


def _parse_table(text: str, source: str) -> np.ndarray:
    rows = []
    for lineno, line in enumerate(text.splitlines(), start=1):
        body = line.split("#", 1)[0].strip()
        if not body:
            continue
        parts = body.replace(",", " ").split()
        if len(parts) != 2:
            raise ValueError(f"{source}, line {lineno}: expected 2 columns (f, value), got {len(parts)}")
        try:
            rows.append((float(parts[0]), float(parts[1]), lineno))
        except ValueError:
            raise ValueError(f"{source}, line {lineno}: not a number: {body!r}") from None
    if len(rows) < 2:
        raise ValueError(f"{source}: a noise curve needs at least 2 rows, found {len(rows)}")
    table = np.array(rows)
    for col, what in ((0, "frequency"), (1, "noise")):
        bad = ~(np.isfinite(table[:, col]) & (table[:, col] > 0))
        if bad.any():
            i = int(np.argmax(bad))
            raise ValueError(
                f"{source}, line {int(table[i, 2])}: {what} must be finite and > 0, got {table[i, col]!r}"
            )
    step = np.diff(table[:, 0])
    if (step <= 0).any():
        i = int(np.argmax(step <= 0)) + 1
        raise ValueError(
            f"{source}, line {int(table[i, 2])}: frequencies must increase strictly "
            f"({table[i, 0]!r} after {table[i - 1, 0]!r})"
        )
    return table[:, :2]


def noise_curve_from_table(name: str, f_hz, values, kind: str = "asd") -> NoiseCurve:
    """A `NoiseCurve` from arrays of frequency [Hz] and ASD [1/sqrt(Hz)] or PSD [1/Hz].

    `kind` is "asd" (values are sqrt(S_n), squared here) or "psd".
    """
    if kind not in ("asd", "psd"):
        raise ValueError(f"kind must be 'asd' or 'psd', got {kind!r}")
    f_hz = np.asarray(f_hz, dtype=float)
    values = np.asarray(values, dtype=float)
    log_s = (2.0 if kind == "asd" else 1.0) * np.log(values)
    return NoiseCurve(name=name, log_f=np.log(f_hz), log_psd=log_s)


def load_noise_curve(path: str | Path, kind: str = "asd", name: str | None = None) -> NoiseCurve:
    """Read a two-column text file `f[Hz] value` (whitespace or comma separated, # comments).

    `kind` says whether the second column is the ASD or the PSD. Malformed files (wrong
    number of columns, non-numeric, non-positive or non-increasing entries) raise
    ValueError naming the file and the line.
    """
    path = Path(path)
    table = _parse_table(path.read_text(), str(path))
    return noise_curve_from_table(name or path.stem, table[:, 0], table[:, 1], kind)


@functools.cache
def noise_curve(name: str) -> NoiseCurve:
    """A shipped noise curve by name (`BUILTIN_CURVES`: "ET-D", "CE2-40-CBO", "ET-10-XYL",
    "ET-15-XYL", "CE-40", "CE-20", "A+", "A#", "V+", "K+", "Voyager-CBO"), read once."""
    if name not in BUILTIN_CURVES:
        raise ValueError(f"unknown noise curve {name!r}; built-in curves are {sorted(BUILTIN_CURVES)}")
    fname, kind = BUILTIN_CURVES[name]
    source = resources.files("jaxsiren").joinpath("data", "psd", fname)
    table = _parse_table(source.read_text(), f"jaxsiren/data/psd/{fname}")
    return noise_curve_from_table(name, table[:, 0], table[:, 1], kind)


# --- Product integration against 1/S_n --------------------------------------------------
#
# Tabulated curves carry narrow features (ET-D: suspension and violin-mode spikes one
# table cell wide, e.g. x15 in ASD at 420 Hz). A rule with nodes mapped onto each event's
# band samples them at random and converges like 1/n. Instead the rough, known factor
# W(u) = f^(-4/3)/S_n(f) (u = ln f) is integrated exactly, table cell by table cell, against
# the interpolation polynomials of a coarse grid of nodes in u; only the remaining factor
# |h|^2 f^(7/3), smooth in u, is interpolated. Panels of two cells use quadratic
# interpolation (Simpson-like, error O(h^4); linear where that would give a negative
# weight); the panel holding an event's upper cut-off
# uses linear interpolation with exact partial integrals (positive weights), so one grid
# serves every event.


def _exp_poly_moments(d, lw_a, lw_b, xp=np, second: bool = True):
    """M_p = ∫ e^{lw} t^p du (p = 0, 1 and, with `second`, 2) over a segment of width d; lw
    linear from lw_a to lw_b.

    t runs from 0 to 1 across the segment. Exact, with Taylor series where the exponent
    changes by less than 1e-3 (where the closed forms cancel).
    """
    x = lw_b - lw_a
    small = xp.abs(x) < 1e-3
    xs = xp.where(small, 1.0, x)
    ex = xp.exp(xs)
    scale = d * xp.exp(lw_a)
    m0 = xp.where(small, 1 + x / 2 + x**2 / 6 + x**3 / 24 + x**4 / 120, xp.expm1(xs) / xs)
    m1 = xp.where(small, 1 / 2 + x / 3 + x**2 / 8 + x**3 / 30 + x**4 / 144, (ex * (xs - 1.0) + 1.0) / xs**2)
    if not second:
        return scale * m0, scale * m1
    m2 = xp.where(
        small, 1 / 3 + x / 4 + x**2 / 10 + x**3 / 36 + x**4 / 168, (ex * (xs**2 - 2 * xs + 2) - 2) / xs**3
    )
    return scale * m0, scale * m1, scale * m2


def _linear_pieces(x_left, x_right, a, b, lw_a, lw_b, xp=np):
    """∫ W (1 - s) and ∫ W s over segments [a, b], each inside the node cell [x_left, x_right];
    s = place in the cell."""
    h = x_right - x_left
    s_a, s_b = (a - x_left) / h, (b - x_left) / h
    m0, m1 = _exp_poly_moments(b - a, lw_a, lw_b, xp, second=False)
    # s = s_a + (s_b - s_a) t along the segment.
    s_int = s_a * m0 + (s_b - s_a) * m1
    return m0 - s_int, s_int


class ProductGrid(eqx.Module):
    """Nodes in u = ln f with exact weights of W(u) = f^(-4/3)/S_n against their interpolants.

    ``product_weights(grid, u_cut)`` gives Omega_k with sum_k Omega_k g(u_k) ≈ ∫^{u_cut} g W du
    for smooth g. Arrays are numpy float64 (see `NoiseCurve`).
    """

    u_nodes: np.ndarray
    """ln f of the n nodes [ln Hz], increasing, n odd."""
    u_fine: np.ndarray
    """Union of nodes and table knots: W is exactly exponential between consecutive points."""
    lw_fine: np.ndarray
    """ln W at u_fine."""
    quad: np.ndarray
    """Quadratic-interpolation weights of each whole panel (two cells) for its 3 nodes."""
    lin_left: np.ndarray
    """∫ W (1 - s) du over each whole cell (n-1,); s is the position within the cell."""
    lin_right: np.ndarray
    """∫ W s du over each whole cell (n-1,)."""
    cum_left: np.ndarray
    """∫ W (1 - s) du from the start of the point's own cell to each u_fine (0 at nodes)."""
    cum_right: np.ndarray
    """∫ W s du from the start of the point's own cell to each u_fine (0 at nodes)."""
    below: np.ndarray
    """(n_panel + 1, n): row p holds the quadratic weights of the whole panels below panel p."""


def product_grid(curve: NoiseCurve, u_lo: float, u_hi: float, n: int) -> ProductGrid:
    """The `ProductGrid` of `curve` with n (odd) nodes uniform in ln f on [u_lo, u_hi] ∩ band."""
    u_lo = max(u_lo, float(curve.log_f[0]))
    u_hi = min(u_hi, float(curve.log_f[-1]))
    if not u_hi > u_lo:
        raise ValueError(f"noise curve {curve.name!r} has no band inside [{np.exp(u_lo)}, {np.exp(u_hi)}] Hz")
    if n < 3 or n % 2 == 0:
        raise ValueError(f"the product grid needs an odd number of nodes >= 3, got {n}")
    nodes = np.linspace(u_lo, u_hi, n)
    knots = curve.log_f[(curve.log_f > u_lo) & (curve.log_f < u_hi)]
    fine = np.unique(np.concatenate([nodes, knots]))
    lw = -(4.0 / 3.0) * fine - np.interp(fine, curve.log_f, curve.log_psd)
    a, b, lw_a, lw_b = fine[:-1], fine[1:], lw[:-1], lw[1:]
    cell = np.clip(np.searchsorted(nodes, a, side="right") - 1, 0, n - 2)
    seg_l, seg_r = _linear_pieces(nodes[cell], nodes[cell + 1], a, b, lw_a, lw_b)
    # Running sums that restart at every node: no subtraction of large running totals, so
    # the weights of low-sensitivity cells keep their digits.
    cum_l, cum_r = np.zeros(fine.size), np.zeros(fine.size)
    for c in range(n - 1):
        seg = np.nonzero(cell == c)[0]
        cum_l[seg[1:]] = np.cumsum(seg_l[seg[:-1]])
        cum_r[seg[1:]] = np.cumsum(seg_r[seg[:-1]])
    # Quadratic Lagrange basis of each panel, restricted to a segment, is a quadratic in t:
    # fit it from t = 0, 1/2, 1 and integrate against the exact moments.
    panel = cell // 2
    y = nodes[2 * panel][:, None] + np.array([0.0, 1.0, 2.0]) * (nodes[1] - nodes[0])
    m0, m1, m2 = _exp_poly_moments(b - a, lw_a, lw_b)
    quad = np.zeros(((n - 1) // 2, 3))
    for j in range(3):
        others = [y[:, i] for i in range(3) if i != j]
        basis = lambda u, o=others, j=j: (u - o[0]) * (u - o[1]) / ((y[:, j] - o[0]) * (y[:, j] - o[1]))  # noqa: E731
        l0, lh, l1 = basis(a), basis(0.5 * (a + b)), basis(b)
        c2 = 2.0 * (l0 - 2.0 * lh + l1)
        c1 = l1 - l0 - c2
        quad[:, j] = np.bincount(panel, l0 * m0 + c1 * m1 + c2 * m2, minlength=(n - 1) // 2)
    lin_l = np.bincount(cell, seg_l, minlength=n - 1)
    lin_r = np.bincount(cell, seg_r, minlength=n - 1)
    # Where W changes steeply within a panel (ET-D's low-frequency wall, a spike) the
    # quadratic weights can turn negative; those panels fall back to linear weights, so
    # every weight is >= 0 and the whitened strain sqrt(weight) h stays defined.
    bad = quad.min(axis=1) < 0
    linear = np.stack([lin_l[0::2], lin_r[0::2] + lin_l[1::2], lin_r[1::2]], axis=1)
    quad[bad] = linear[bad]
    # Row p: the panels i < p, a running sum over panels (a node gets at most two
    # nonzero terms, the last node of panel i-1 and the first of panel i, so the sum is
    # exact whatever its order).
    n_panel = (n - 1) // 2
    each = np.zeros((n_panel, n))
    for k in range(3):
        each[np.arange(n_panel), 2 * np.arange(n_panel) + k] = quad[:, k]
    below = np.concatenate([np.zeros((1, n)), np.cumsum(each, axis=0)])
    return ProductGrid(
        u_nodes=nodes,
        u_fine=fine,
        lw_fine=lw,
        quad=quad,
        lin_left=lin_l,
        lin_right=lin_r,
        cum_left=cum_l,
        cum_right=cum_r,
        below=below,
    )


def stack_grids(grids) -> ProductGrid:
    """Several `ProductGrid` of the same node count as one, each array with a leading axis
    (one row per grid), so that one ``vmap`` integrates every detector of a network.

    The per-table-point arrays differ in length between curves; shorter ones are padded
    past their last node (u_fine continues upwards, W flat, running sums 0), which
    `product_weights` never reaches: a cut at or beyond the last node takes every panel.
    """
    grids = list(grids)
    if len({g.u_nodes.shape[0] for g in grids}) != 1:
        raise ValueError("stacked product grids must have the same number of nodes")
    m = max(g.u_fine.shape[0] for g in grids)

    def padded(g: ProductGrid) -> ProductGrid:
        k = m - g.u_fine.shape[0]
        return ProductGrid(
            u_nodes=g.u_nodes,
            u_fine=np.concatenate([g.u_fine, g.u_fine[-1] + np.arange(1.0, k + 1.0)]),
            lw_fine=np.concatenate([g.lw_fine, np.full(k, g.lw_fine[-1])]),
            quad=g.quad,
            lin_left=g.lin_left,
            lin_right=g.lin_right,
            cum_left=np.concatenate([g.cum_left, np.zeros(k)]),
            cum_right=np.concatenate([g.cum_right, np.zeros(k)]),
            below=g.below,
        )

    return jax.tree.map(lambda *xs: np.stack(xs), *[padded(g) for g in grids])


@jit_when_concrete
def product_weights(grid: ProductGrid, u_cut):
    """Omega_k, shape (n,), of `ProductGrid` for an upper cut-off u_cut = ln f_cut.

    Whole panels below the cut: quadratic weights (one row of `ProductGrid.below`); the
    panel holding the cut: linear weights with the exact partial integral; above: zero.
    Only the (at most four) weights of the cut panel are computed per call, which keeps
    the per-event program small (it is inlined into every SNR and Fisher program): the
    table entries it needs are read with one `dynamic_slice` per table (indices are
    clipped into range first, so jnp indexing's wrap-around of negative indices, five
    operations per read, is not needed).
    """
    x, fine = jnp.asarray(grid.u_nodes), jnp.asarray(grid.u_fine)
    n, m = x.shape[0], fine.shape[0]
    u = jnp.clip(u_cut, x[0], x[-1])
    everything = u >= x[-1]
    c = jnp.clip(jnp.searchsorted(x, u, side="right") - 1, 0, n - 2)
    p = jnp.where(everything, (n - 1) // 2, c // 2)
    # The cut cell c, whole up to the table point fine[j] <= u (running sums) plus the
    # exact partial integral from fine[j] to u; fine[j] lies in cell c (nodes are in fine).
    j = jnp.clip(jnp.searchsorted(fine, u, side="right") - 1, 0, m - 2)
    at_j = jnp.stack([fine, *(jnp.asarray(a) for a in (grid.lw_fine, grid.cum_left, grid.cum_right))], 1)
    (f0, lw0, cum_l, cum_r), (f1, lw1, _, _) = jax.lax.dynamic_slice_in_dim(at_j, j, 2)
    x0, x1 = jax.lax.dynamic_slice_in_dim(x, c, 2)
    slope = (lw1 - lw0) / (f1 - f0)
    part_l, part_r = _linear_pieces(x0, x1, f0, u, lw0, lw0 + slope * (u - f0), jnp)
    cut_l, cut_r = cum_l + part_l, cum_r + part_r
    # The panel's first cell, whole, when the cut is in its second (c odd, so c - 1 >= 0).
    whole = (c % 2 == 1) & ~everything
    lin = jnp.stack([jnp.asarray(grid.lin_left), jnp.asarray(grid.lin_right)], 1)
    prev_l, prev_r = jax.lax.dynamic_index_in_dim(lin, jnp.maximum(c - 1, 0), keepdims=False)
    k = jnp.arange(n)
    left = jnp.where((k == c) & ~everything, cut_l, jnp.where(whole & (k == c - 1), prev_l, 0.0))
    right = jnp.where((k == c + 1) & ~everything, cut_r, jnp.where(whole & (k == c), prev_r, 0.0))
    below = jax.lax.dynamic_index_in_dim(jnp.asarray(grid.below), p, keepdims=False)
    return below + (left + right)
