"""How jaxsiren's programs are compiled: `jit`, an `eqx.filter_jit` with per-program options.

On the CPU, XLA's newer MLIR fusion emitters spend ~40% more compile time on our
programs (elementwise strains over events x detectors x frequencies) than the classic
emitters, for the same run time and bit-identical results (measured on the (d_L, v)
Fisher program of ET+CE: 1.06 s against 0.65 s to compile; 8 and 256 events per chunk
run equally fast). The option is given per program (``jax.jit(compiler_options=...)``),
so no global JAX state changes and a user's own programs are untouched. It is applied
only where the default backend is the CPU and only if this XLA knows it (checked once
by compiling a one-operation program); elsewhere `jit` is plain `eqx.filter_jit`.
``jit(fun, quick=True)`` also skips LLVM's optimisation passes, for small programs.

`jit_when_concrete` is for the small public functions a user calls on values (antenna
patterns, noise curves, waveforms, jet profiles and peak fluxes, priors' draws, SFR
models): one program per call signature there, and the function itself inside the
programs that trace it.
"""

import functools
import inspect

import equinox as eqx
import jax
import jax.numpy as jnp

from jaxsiren._checks import all_concrete
from jaxsiren._program_store import NOT_STORED, active_store

CPU_COMPILER_OPTIONS = {"xla_cpu_use_fusion_emitters": False}
QUICK_CPU_COMPILER_OPTIONS = {**CPU_COMPILER_OPTIONS, "xla_backend_optimization_level": 0}
"""For programs whose compile time dominates their run time (jaxsiren's chunks of fewer than
`_chunks.QUICK_BELOW` events: a few interactive events): LLVM without optimisation passes compiles the
README's ten-line forecast's two programs ~40% faster and runs them ~2x slower (6 ms
instead of 3 ms for 8 events); results agree with the optimised programs to ~1e-15."""


@functools.cache
def _cpu_options_supported() -> bool:
    try:
        jax.jit(jnp.negative, compiler_options=QUICK_CPU_COMPILER_OPTIONS).lower(1.0).compile()
    except Exception:  # an XLA without the option: "No such compile option"
        return False
    return True


def compiler_options(quick: bool = False) -> dict:
    """The options jaxsiren compiles with on the current default backend (`quick`: see
    `QUICK_CPU_COMPILER_OPTIONS`)."""
    if jax.default_backend() == "cpu" and _cpu_options_supported():
        return dict(QUICK_CPU_COMPILER_OPTIONS if quick else CPU_COMPILER_OPTIONS)
    return {}


def jit(fun=None, *, quick: bool = False, **jit_kwargs):
    """`eqx.filter_jit(fun, **jit_kwargs)` that compiles with `compiler_options(quick)`.

    Usable as ``@jit`` or ``jit(fun)``. The backend is looked up at the first call, not at
    import (looking it up would start JAX's runtime). Called inside a caller's trace (its
    `jit` or `grad`), where JAX accepts no compile options on a nested jit, it is plain
    `eqx.filter_jit`: the caller's top-level program is what gets compiled. Inside a
    `jaxsiren._program_store.program_store` block (the CLI's) a call on values runs the
    program's stored executable, tracing nothing.
    """
    if fun is None:
        return functools.partial(jit, quick=quick, **jit_kwargs)
    versions = {}

    @functools.wraps(fun)
    def call(*args, **kwargs):
        concrete = all_concrete((args, kwargs))
        options = compiler_options(quick) if concrete else {}
        store = active_store() if concrete and not jit_kwargs else None
        if store is not None:
            out = store.call(fun, options, args, kwargs)
            if out is not NOT_STORED:
                return out
        key = tuple(sorted(options.items()))
        if key not in versions:
            extra = {"compiler_options": options} if options else {}
            versions[key] = eqx.filter_jit(fun, **jit_kwargs, **extra)
        return versions[key](*args, **kwargs)

    return call


def jit_when_concrete(fun=None, *, static_argnames: tuple[str, ...] = ()):
    """`fun` compiled as one program when it is called on values, and `fun` itself inside
    a caller's trace.

    A user's eager call (an antenna pattern, a noise curve at some frequencies) then costs
    one compile per argument structure and shapes instead of one per array operation it
    makes (~40 ms each on a 2-core CPU), and runs as one fused program. With a tracer
    among its arguments (inside a caller's `jit`, `vmap` or `grad`, as in every SNR and
    Fisher program, whose detectors are inputs) the function is traced inline, so the
    caller's program is the one it would be without the wrapper; a call whose arguments
    are all values stays one nested program even inside a trace, which XLA inlines.
    Every leaf of the arguments is an input of the compiled program, Python floats (a
    detector's angles, ``t=0.0``) too, so a new value compiles nothing; only the
    `static_argnames` (Python flags the function branches on, such as
    ``earth_rotation``) are part of the program. Usable as ``@jit_when_concrete`` or
    ``@jit_when_concrete(static_argnames=...)``.
    """
    if fun is None:
        return functools.partial(jit_when_concrete, static_argnames=static_argnames)
    compiled = jax.jit(fun, static_argnames=static_argnames)
    signature = inspect.signature(fun)

    @functools.wraps(fun)
    def call(*args, **kwargs):
        if not all_concrete((args, kwargs)):
            return fun(*args, **kwargs)
        if static_argnames:  # one program per flag value, however it was passed (or defaulted)
            bound = signature.bind(*args, **kwargs)
            bound.apply_defaults()
            args, kwargs = bound.args, bound.kwargs
        return compiled(*args, **kwargs)

    return call
