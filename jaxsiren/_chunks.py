"""One compiled program per event chunk, reused for every batch size.

Batched entry points (`snr`, `fisher_matrix`, `distance_error`, the catalog) run a jitted
function of exactly `chunk_size` events, padded and masked at the end: a batch of 1,000
events and one of 1,001 call the same executable, so a new batch size costs no
compilation. Continuous parameters inside the shared pytrees (a detector's latitude, a
prior's sigma_v) are made arrays at this boundary (`as_traced`), so a new value is a new
input, not a new program; only structure (shapes, static fields) recompiles.

Inside a user's own `jit`/`grad` (any input a tracer) the same chunk program is traced
into the caller's computation with `lax.map` instead, so gradients flow through it.

Devices. The event axis is split over a one-axis mesh ("events") of every device JAX
sees (`event_mesh`; `devices=` on the entry points picks others). Each device runs the
same chunk program on its own contiguous block of events under `jax.shard_map`, so a
result does not depend on how many devices computed it. On one device nothing changes.
Under `jax.distributed` the mesh spans every process's devices: each process computes its
share and the results are gathered to every process (`jaxsiren --distributed`).
"""

import functools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.experimental import multihost_utils
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

from jaxsiren._checks import all_concrete
from jaxsiren._compile import jit

EVENT_AXIS = "events"
"""Name of the mesh axis the event batch is sharded over."""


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


def as_input(x):
    """`x` as an input of a compiled program: jax arrays (and tracers) as they are, anything
    else as a float64 host array (a Python float would be a static value under
    `eqx.filter_jit`, a program per value; ``jnp.asarray`` of a host array would compile a
    copy per shape)."""
    return x if isinstance(x, jax.Array) else np.asarray(x, dtype=float)


DEFAULT_CHUNK = 256
"""Events per compiled chunk (peak memory ~ chunk * n_det * n_freq * k complex numbers)."""
QUICK_BELOW = 64
"""Chunks shorter than this (batches of a few interactive events) compile without LLVM's
optimisation passes (`jaxsiren._compile`): ~30% less compile time, ~2.5x the run time.
Longer chunks (a 100-event catalog's 128) are optimised: their run time counts, and a
warm run reads them from the compilation cache (9x9 Fisher of 100 ET+CE events: 0.23 s
against 0.52 s quick)."""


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


def event_mesh(devices=None) -> Mesh | None:
    """The one-axis ("events") mesh to shard an event batch over, or None for one device.

    `devices`: None (every device JAX sees: the local ones, or under `jax.distributed`
    every process's), an int n (the first n of them), a sequence of `jax.Device`, or a
    one-axis `jax.sharding.Mesh`.
    """
    if isinstance(devices, Mesh):
        if devices.devices.ndim != 1:
            raise ValueError(
                f"devices: a mesh must have one axis (the events), got axes {devices.axis_names}"
            )
        mesh = devices
    else:
        available = jax.devices()
        if devices is None:
            chosen = available
        elif isinstance(devices, int | np.integer) and not isinstance(devices, bool):
            if not 1 <= devices <= len(available):
                raise ValueError(
                    f"devices must be in [1, {len(available)}] (the devices JAX sees), got {devices}"
                )
            chosen = available[: int(devices)]
        else:
            chosen = list(devices)
            if not chosen or not all(isinstance(d, jax.Device) for d in chosen):
                raise ValueError("devices must be None, an int, a non-empty sequence of jax.Device or a Mesh")
        mesh = Mesh(np.array(chosen), (EVENT_AXIS,))
    return None if mesh.size == 1 and jax.process_count() == 1 else mesh


def to_device(x, mesh: Mesh | None = None):
    """A host (numpy) result as a jax Array, without compiling anything; tracers pass through.

    With a mesh of one process, an array whose leading axis divides the device count is
    sharded over it (``x.sharding`` spans the devices) until the caller gathers it; other
    arrays, and every array under `jax.distributed` (already gathered to each process),
    go to the default device. (``jnp.asarray`` of a numpy array compiles a small copy
    program per new shape; this compiles nothing.)
    """
    if not isinstance(x, np.ndarray):
        return x
    if mesh is not None and not mesh.is_multi_process and x.ndim and x.shape[0] % mesh.size == 0:
        return jax.device_put(x, NamedSharding(mesh, P(mesh.axis_names[0])))
    return jax.device_put(x)


def map_chunks(program, batch, shared, chunk_size: int, mesh: Mesh | None = None):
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

    `mesh` (from `event_mesh`): the batch is padded to ``devices * chunks * chunk``
    events and device d owns the contiguous block d; in both branches each device runs
    the same chunk program on chunks of the same length as on one device.
    """
    leaves = jax.tree.leaves(batch)
    n = int(leaves[0].shape[0])
    if n == 0:
        raise ValueError("the event batch is empty")
    if mesh is not None:
        return _map_chunks_sharded(program, batch, as_traced(shared), chunk_size, mesh, n)
    chunk = chunk_length(n, chunk_size)
    n_chunks = -(-n // chunk)
    pad = n_chunks * chunk - n
    shared = as_traced(shared)
    if all_concrete((batch, shared)):
        host = jax.tree.map(lambda x: pad_to(np.asarray(x), n + pad, np), batch)
        compiled = _jitted(program, chunk < QUICK_BELOW)
        outs = [
            compiled(jax.tree.map(lambda x, i=i: x[i * chunk : (i + 1) * chunk], host), shared)
            for i in range(n_chunks)
        ]
        return jax.tree.map(lambda *xs: np.concatenate([np.asarray(x) for x in xs])[:n], *outs)
    padded = jax.tree.map(lambda x: pad_to(x, n + pad, jnp), batch)
    stacked = jax.tree.map(lambda x: x.reshape(n_chunks, chunk, *x.shape[1:]), padded)
    # Rematerialised: under grad only a chunk's inputs are kept, not its intermediates
    # (thousands of complex strain values per event), so memory stays bounded.
    out = jax.lax.map(jax.checkpoint(lambda c: program(c, shared)), stacked)
    return jax.tree.map(lambda x: x.reshape(n_chunks * chunk, *x.shape[2:])[:n], out)


def pad_to(x, total, xp=np):
    """`x` padded along its first axis to `total` rows with copies of its last row (a real
    event, so no padded lane can produce NaN)."""
    n = x.shape[0]
    return xp.concatenate([x, xp.repeat(x[-1:], total - n, axis=0)]) if total > n else xp.asarray(x)


def in_blocks(fn, batch, block: int, xp=np):
    """``fn(b)`` over blocks b of exactly `block` rows of `batch` (a pytree of host arrays
    with one leading axis), the last padded with copies of the last row (`pad_to`), so any
    batch size runs one compiled program. The outputs (pytrees with the same leading axis)
    are joined with `xp` (numpy: host arrays) and cut back to the batch."""
    n = int(jax.tree.leaves(batch)[0].shape[0])
    total = n + -n % block
    padded = jax.tree.map(lambda x: pad_to(np.asarray(x), total), batch)
    outs = [fn(jax.tree.map(lambda x, lo=lo: x[lo : lo + block], padded)) for lo in range(0, total, block)]
    if len(outs) == 1:
        return jax.tree.map(lambda x: xp.asarray(x)[:n], outs[0])
    return jax.tree.map(lambda *xs: xp.concatenate([xp.asarray(x) for x in xs])[:n], *outs)


def _map_chunks_sharded(program, batch, shared, chunk_size, mesh, n):
    n_dev = mesh.size
    # The chunk length of one device, whatever the device count: the same program on the
    # same chunk shapes, so the numbers do not depend on how many devices computed them.
    chunk = chunk_length(n, chunk_size)
    per_dev = -(-n // (n_dev * chunk))  # chunks per device
    total = n_dev * per_dev * chunk
    if all_concrete((batch, shared)):
        # (device, chunk index, event in chunk, ...): step i computes chunk i of every device.
        host = jax.tree.map(
            lambda x: pad_to(np.asarray(x), total, np).reshape(n_dev, per_dev, chunk, *x.shape[1:]), batch
        )
        sharding = NamedSharding(mesh, P(mesh.axis_names[0]))
        compiled = _sharded(program, mesh, False, quick=chunk < QUICK_BELOW)
        steps = []
        for i in range(per_dev):
            step = jax.tree.map(
                lambda x, i=i: _global(x[:, i].reshape(n_dev * chunk, *x.shape[3:]), sharding), host
            )
            steps.append(compiled(step, shared))
        # Back to (device, chunk index, ...) order, i.e. the events' own order.
        out = jax.tree.map(
            lambda *xs: np.stack([_gathered(x).reshape(n_dev, chunk, *x.shape[1:]) for x in xs], axis=1),
            *steps,
        )
        return jax.tree.map(lambda x: x.reshape(total, *x.shape[3:])[:n], out)
    padded = jax.tree.map(lambda x: pad_to(x, total, jnp), batch)
    out = _sharded(program, mesh, True, chunk)(padded, shared)
    return jax.tree.map(lambda x: x[:n], out)


def _global(x: np.ndarray, sharding: NamedSharding):
    """A host array (the same on every process) as a global array sharded over the mesh;
    each process transfers only its own devices' blocks."""
    return jax.make_array_from_callback(x.shape, sharding, lambda idx: x[idx])


def _gathered(x) -> np.ndarray:
    """A global result as one host array on this process (all-gathered across processes)."""
    if x.is_fully_addressable:
        return np.asarray(x)
    return np.asarray(multihost_utils.process_allgather(x, tiled=True))


@functools.cache
def _sharded(program, mesh: Mesh, traced: bool, chunk: int = 0, quick: bool = False):
    """`program` under `jax.shard_map` over `mesh`'s event axis, jitted (concrete inputs) or
    as a traceable function whose per-device block runs as `lax.map` over chunks of `chunk`
    (traced inputs, each chunk rematerialised as in the one-device branch). `quick` as in
    `_jitted`, so each device compiles what one device would."""
    spec = P(mesh.axis_names[0])

    def run(batch, shared):
        dynamic, static = eqx.partition(shared, eqx.is_array)

        def local(block, dyn):
            sh = eqx.combine(dyn, static)
            if not traced:
                return program(block, sh)
            m = jax.tree.leaves(block)[0].shape[0] // chunk
            stacked = jax.tree.map(lambda x: x.reshape(m, chunk, *x.shape[1:]), block)
            out = jax.lax.map(jax.checkpoint(lambda c: program(c, sh)), stacked)
            return jax.tree.map(lambda x: x.reshape(m * chunk, *x.shape[2:]), out)

        return jax.shard_map(local, mesh=mesh, in_specs=(spec, P()), out_specs=spec, check_vma=False)(
            batch, dynamic
        )

    return run if traced else jit(run, quick=quick)


@functools.cache
def _jitted(program, quick: bool = False):
    """One jitted wrapper per program function (its cache holds the executables); `quick`
    for chunks of small batches, whose compile time dominates (`jaxsiren._compile`)."""
    return jit(program, quick=quick)
