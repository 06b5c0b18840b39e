"""One compiled program per event chunk, reused for every batch size.

Batched entry points (`snr`, `fisher_matrix`, `distance_error`, the catalog) run a jitted
function of exactly `chunk_size` events, padded and masked at the end: a batch of 1,000
events and one of 1,001 call the same executable, so a new batch size costs no
compilation. Continuous parameters inside the shared pytrees (a detector's latitude, a
prior's sigma_v) are made arrays at this boundary (`as_traced`), so a new value is a new
input, not a new program; only structure (shapes, static fields) recompiles.

Inside a user's own `jit`/`grad` (any input a tracer) the same chunk program is traced
into the caller's computation with `lax.map` instead, so gradients flow through it.
"""

import functools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from jaxsiren._checks import is_concrete


def as_traced(tree):
    """`tree` with its Python float leaves as float64 numpy arrays (traced by filter_jit).

    `eqx.filter_jit` treats non-array leaves as static: a detector built with
    ``gamma=0.3`` (or edited with ``eqx.tree_at(..., 0.3)``) would otherwise compile a
    new program for every value. Ints and bools stay static (they are structure).
    """

    def leaf(x):
        if isinstance(x, float) and not isinstance(x, bool):
            return np.asarray(x, dtype=np.float64)
        return x

    return jax.tree.map(leaf, tree)


DEFAULT_CHUNK = 256
"""Events per compiled chunk (peak memory ~ chunk * n_det * n_freq * k complex numbers)."""


def all_concrete(tree) -> bool:
    """True if no leaf of `tree` is a tracer."""
    return all(is_concrete(x) for x in jax.tree.leaves(tree))


def broadcast_flat(arrays, core_ndims):
    """Broadcast `arrays` over their batch axes and flatten those to one axis of length N.

    ``core_ndims[i]`` trailing axes of ``arrays[i]`` are its own (2 for a 2x2 Fisher
    block, 0 for a scalar per event). Returns (flat arrays, batch shape). Concrete inputs
    are reshaped with numpy on the host (no XLA program per new shape).
    """
    xp = np if all_concrete(arrays) else jnp
    arrays = [xp.asarray(a, dtype=float) for a in arrays]
    batch = [a.shape[: a.ndim - k] for a, k in zip(arrays, core_ndims, strict=True)]
    shape = tuple(np.broadcast_shapes(*batch))
    flat = [
        xp.broadcast_to(a, shape + a.shape[a.ndim - k :]).reshape(-1, *a.shape[a.ndim - k :])
        for a, k in zip(arrays, core_ndims, strict=True)
    ]
    return flat, shape


MIN_CHUNK = 8


def chunk_length(n: int, chunk_size: int) -> int:
    """Events per compiled chunk: `chunk_size`, or for smaller batches the power of two
    (at least MIN_CHUNK) that holds them, so a handful of events does not pay for
    `chunk_size` and there are at most log2(chunk_size/MIN_CHUNK) + 1 programs per network."""
    if chunk_size < 1:
        raise ValueError(f"chunk_size must be >= 1, got {chunk_size}")
    if n >= chunk_size:
        return int(chunk_size)
    return int(min(chunk_size, max(MIN_CHUNK, 1 << (n - 1).bit_length())))


def to_device(x):
    """A host (numpy) result as a jax Array, without compiling anything; tracers pass through.

    (``jnp.asarray`` of a numpy array compiles a small copy program per new shape.)
    """
    return jax.device_put(x) if isinstance(x, np.ndarray) else x


def map_chunks(program, batch, shared, chunk_size: int):
    """``program(chunk, shared)`` over the leading axis of `batch`, in chunks of `chunk_size`.

    `program` maps a pytree of arrays with leading axis `chunk_size` (and the `shared`
    pytree) to a pytree of arrays with the same leading axis; it must be jittable with
    `eqx.filter_jit` (static parts of `shared` are its structure; `program` must be a
    module-level function, the key of its compiled cache). The last chunk is padded
    with copies of the last event, so no padded lane can produce NaN, and cut off again.

    Concrete inputs: one compiled executable per (program, shared structure, chunk
    length), called chunk by chunk from Python (dispatch is asynchronous, so chunks
    pipeline); the result is gathered into host (numpy) arrays. Traced inputs: the chunks
    run under `lax.map` inside the caller's trace (each chunk `jax.checkpoint`-ed) and the
    result is traced.
    """
    leaves = jax.tree.leaves(batch)
    n = int(leaves[0].shape[0])
    if n == 0:
        raise ValueError("the event batch is empty")
    chunk = chunk_length(n, chunk_size)
    n_chunks = -(-n // chunk)
    pad = n_chunks * chunk - n
    shared = as_traced(shared)
    if all_concrete((batch, shared)):
        host = jax.tree.map(np.asarray, batch)
        if pad:
            host = jax.tree.map(lambda x: np.concatenate([x, np.repeat(x[-1:], pad, axis=0)]), host)
        compiled = _jitted(program)
        outs = [
            compiled(jax.tree.map(lambda x, i=i: x[i * chunk : (i + 1) * chunk], host), shared)
            for i in range(n_chunks)
        ]
        return jax.tree.map(lambda *xs: np.concatenate([np.asarray(x) for x in xs])[:n], *outs)
    padded = jax.tree.map(
        lambda x: jnp.concatenate([x, jnp.repeat(x[-1:], pad, axis=0)]) if pad else jnp.asarray(x), batch
    )
    stacked = jax.tree.map(lambda x: x.reshape(n_chunks, chunk, *x.shape[1:]), padded)
    # Rematerialised: under grad only a chunk's inputs are kept, not its intermediates
    # (thousands of complex strain values per event), so memory stays bounded.
    out = jax.lax.map(jax.checkpoint(lambda c: program(c, shared)), stacked)
    return jax.tree.map(lambda x: x.reshape(n_chunks * chunk, *x.shape[2:])[:n], out)


@functools.cache
def _jitted(program):
    """One `eqx.filter_jit` wrapper per program function (its cache holds the executables)."""
    return eqx.filter_jit(program)
