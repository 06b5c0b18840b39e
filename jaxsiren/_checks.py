"""Small guards shared by entry points: float64 and concrete-input validation."""

import jax
import numpy as np

X64_LINE = 'jax.config.update("jax_enable_x64", True)'


def require_x64(what: str) -> None:
    """Raise if float64 is off: `what` needs it (SNR grids, Fisher inversion, catalogs)."""
    if not jax.config.jax_enable_x64:
        raise RuntimeError(
            f"{what} needs float64 (whitened strains and Fisher inversions lose all digits "
            f"in float32). Add this line before using jaxsiren: {X64_LINE}"
        )


def is_concrete(x) -> bool:
    """True if `x` holds values (not a tracer inside jit/vmap/grad)."""
    return not isinstance(x, jax.core.Tracer)


def all_concrete(tree) -> bool:
    """True if no leaf of `tree` is a tracer."""
    return all(is_concrete(x) for x in jax.tree.leaves(tree))


def check_range(name: str, x, lo: float, hi: float, *, lo_open=False, hi_open=False) -> None:
    """Raise ValueError naming `name` and its range if a concrete `x` leaves it.

    Tracers are skipped: inside jit use the `validate` helpers of each module instead.
    """
    if not is_concrete(x):
        return
    a = np.asarray(x)
    if a.dtype.kind not in "biuf":
        raise ValueError(f"{name} must be a real number or array of them; got {x!r}")
    bad = ~np.isfinite(a)
    bad |= (a <= lo) if lo_open else (a < lo)
    bad |= (a >= hi) if hi_open else (a > hi)
    if np.any(bad):
        first = a[bad].ravel()[0]
        lb = "(" if lo_open else "["
        rb = ")" if hi_open else "]"
        raise ValueError(f"{name} must lie in {lb}{lo}, {hi}{rb}; got {first!r}")
