"""Compiled programs kept on disk between processes, so a warm run neither traces nor lowers.

JAX's persistent compilation cache saves XLA's compile, but each new process still traces
every program from Python and lowers it to StableHLO before the cache is asked: on a warm
``jaxsiren reproduce --fast`` that was ~11 s of ~33 s (a (d_L, v) Fisher chunk of ET+CE:
~0.4 s to trace and 0.1 s to lower, against 0.1 s to read its executable back). A
`ProgramStore` keeps the executables of `jaxsiren._compile.jit` programs themselves
(`jax.experimental.serialize_executable`), under a key of everything that decides what a
trace would give:

- the function (module and qualified name) and its compile options;
- its arguments' static part (`eqx.partition` by `eqx.is_array`, pickled) and each array
  leaf's path, shape, dtype and weak type;
- the program's world: every file of the jaxsiren package (Python files by their syntax
  tree without docstrings, `_file_digest`), the versions of Python and of every library a
  trace runs (`LIBRARIES`), JAX's configuration (float64 and the rest), $XLA_FLAGS, the
  backend and its device, and the host CPU's model and instruction-set flags (an
  executable is machine code).

A changed line of code, library, flag or machine is a new key, never a stale program; an
edited comment or docstring keeps the stored programs. What the key cannot see is code
changed at run time (a monkeypatched function): run such code without the store
(``jaxsiren --no-compile-cache``). Loading an executable runs code from
the file: the store is for a user's own cache folder, never for files from elsewhere.

Only calls inside a `program_store` block (the CLI's `compile_cache`; an entry point's
choice, like JAX's own cache: the library never opens one) use it, on one device and one
process. PRNG keys go in as their raw data. A call that cannot use it (a function defined
inside another, a static argument that does not pickle or hash) runs as it would without
the store; a program that compiles but cannot be written (PRNG keys among its outputs, a
host callback, an executable JAX read from its own cache, which serialises without its
machine code) is used in this process only. Non-array outputs come back as they are, as
from `eqx.filter_jit`. Results are bit for bit those of the same program traced afresh
(tests/test_program_store.py, in a fresh process). The first compile registers a JAX
monitoring listener that counts JAX's cache hits (`_compile_fresh`).
"""

import ast
import collections
import contextlib
import contextvars
import functools
import hashlib
import importlib.metadata
import os
import pickle
import platform
import sys
import zlib
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

LIBRARIES = ("jax", "jaxlib", "numpy", "equinox", "jaxtyping", "blackjax", "tinygp", "optimistix")
"""Distributions whose code runs while a jaxsiren program is traced (their versions key it)."""
_UNKEYED_CONFIG = ("compilation_cache", "persistent_cache", "log_compiles", "explain_cache_misses")
"""JAX options about caching and logging, which change no program (left out of the key)."""
NOT_STORED = object()
"""What `ProgramStore.call` returns when a call cannot use the store."""

_ACTIVE: contextvars.ContextVar["ProgramStore | None"] = contextvars.ContextVar(
    "jaxsiren_program_store", default=None
)


def active_store() -> "ProgramStore | None":
    """The store of the enclosing `program_store` block, or None."""
    return _ACTIVE.get()


@contextlib.contextmanager
def program_store(folder):
    """Use a `ProgramStore` in `folder` for jaxsiren's programs while the block runs."""
    token = _ACTIVE.set(ProgramStore(folder))
    try:
        yield _ACTIVE.get()
    finally:
        _ACTIVE.reset(token)


class ProgramStore:
    """Executables of jaxsiren programs in ``folder/KEY.bin`` (see the module docstring)."""

    def __init__(self, folder):
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self._programs: dict = {}  # in-process: call signature -> `_entry`'s result
        self.loaded = self.stored = 0  # programs read back from disk / written this process
        self.skipped: collections.Counter = collections.Counter()  # why calls ran without the store

    def call(self, fun, options: dict, args: tuple, kwargs: dict):
        """``fun(*args, **kwargs)`` through a stored (or newly stored) executable, or
        `NOT_STORED` when this call cannot use the store (the caller then runs it as usual)."""
        if not _storable(fun):
            self.skipped["not a module-level function on one device"] += 1
            return NOT_STORED
        dynamic, static = eqx.partition((args, kwargs), eqx.is_array)
        leaves, in_tree = jax.tree.flatten(dynamic)
        static_leaves, static_tree = jax.tree.flatten(static)
        # PRNG keys go in as their raw data (a loaded executable takes no key-typed input)
        # and are wrapped again inside the program; their implementation joins the key.
        impls = tuple(_key_impl(x) for x in leaves)
        leaves = [_raw(x, impl) for x, impl in zip(leaves, impls, strict=True)]
        avals = tuple(
            (np.shape(x), x.dtype, bool(getattr(x, "weak_type", False)), impl)
            for x, impl in zip(leaves, impls, strict=True)
        )
        options_key = tuple(sorted(options.items()))
        try:
            config = _config_values()
            memo = (fun, options_key, in_tree, static_tree, tuple(static_leaves), avals, config)
            entry = self._programs.get(memo)
        except TypeError:  # an unhashable static leaf: no program key (eqx.filter_jit needs one too)
            self.skipped["unhashable static argument"] += 1
            return NOT_STORED
        if entry is None:
            entry = self._programs[memo] = self._entry(fun, options, in_tree, static, leaves, avals, config)
        if entry is NOT_STORED:
            return NOT_STORED
        executable, out_tree, out_static = entry
        return eqx.combine(jax.tree.unflatten(out_tree, executable(*leaves)), out_static)

    def _entry(self, fun, options, in_tree, static, leaves, avals, config):
        """(executable, output treedef, output's static part), read from disk or compiled
        (and written if it can be), or `NOT_STORED`."""
        try:
            paths = [jax.tree_util.keystr(p) for p, _ in jax.tree_util.tree_flatten_with_path(
                jax.tree.unflatten(in_tree, range(len(leaves))))[0]]  # fmt: skip
            shapes = [(shape, str(dtype), weak, impl) for shape, dtype, weak, impl in avals]
            signature = pickle.dumps(
                (fun.__module__, fun.__qualname__, sorted(options.items()), static, paths, shapes),
                protocol=5,
            )
        except Exception:  # a static argument that does not pickle
            self.skipped["static argument does not pickle"] += 1
            return NOT_STORED
        config_bytes = repr(list(zip(_keyed_config(), config, strict=True))).encode()
        key = hashlib.sha256(_world() + config_bytes + signature).hexdigest()
        path = self.folder / f"{key}.bin"
        entry = self._read(path)
        if entry is not None:
            self.loaded += 1
            return entry
        impls = [aval[3] for aval in avals]
        out_box = []

        def flat(*xs):
            xs = [_typed(x, impl) for x, impl in zip(xs, impls, strict=True)]
            call_args, call_kwargs = eqx.combine(jax.tree.unflatten(in_tree, xs), static)
            # Non-array outputs are returned as they are, as `eqx.filter_jit` does.
            out_dynamic, out_static = eqx.partition(fun(*call_args, **call_kwargs), eqx.is_array)
            out_leaves, out_tree = jax.tree.flatten(out_dynamic)
            out_box.append((out_tree, out_static))
            return out_leaves

        # The program's name carries the key, so JAX's own cache holds it under this key
        # only (see `_compile_fresh`).
        flat.__name__ = flat.__qualname__ = f"{fun.__name__}__{key[:16]}"
        try:
            lowered = jax.jit(flat, compiler_options=options or None).lower(*leaves)
        except Exception:  # e.g. a non-array output; the usual path runs it (and raises what it raises)
            self.skipped["does not lower as a flat program"] += 1
            return NOT_STORED
        executable, fresh = _compile_fresh(lowered)
        out_tree, out_static = out_box[-1]
        reason = _unstorable(lowered, fresh)
        if reason:
            self.skipped[reason] += 1  # used in this process only
        else:
            self._write(path, executable, out_tree, out_static)
        return executable, out_tree, out_static

    def _read(self, path: Path):
        if not path.is_file():
            return None
        from jax.experimental import serialize_executable

        _prepare_custom_calls()
        try:
            record = pickle.loads(zlib.decompress(path.read_bytes()))
            payload, in_tree, flat_out_tree, skeleton, out_static = record
            executable = serialize_executable.deserialize_and_load(payload, in_tree, flat_out_tree)
            return executable, jax.tree.structure(skeleton), out_static
        except Exception:  # unreadable, truncated or from another build: compile it again
            return None

    def _write(self, path: Path, executable, out_tree, out_static) -> None:
        from jax.experimental import serialize_executable

        tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
        try:
            payload, in_tree, flat_out_tree = serialize_executable.serialize(executable)
            skeleton = jax.tree.unflatten(out_tree, [0] * out_tree.num_leaves)  # pickles; a treedef may not
            record = (payload, in_tree, flat_out_tree, skeleton, out_static)
            blob = zlib.compress(pickle.dumps(record, protocol=5), 1)
            tmp.write_bytes(blob)
            os.replace(tmp, path)  # readers see a whole file or none
            self.stored += 1
        except Exception as exc:  # constants XLA cannot serialise, a full disk: run without storing
            self.skipped[f"not written: {type(exc).__name__}: {str(exc)[:80]}"] += 1
            with contextlib.suppress(OSError):
                tmp.unlink(missing_ok=True)


_HITS = [0]
"""JAX persistent-cache hits seen by `_count_hits` (registered at the first compile)."""


def _count_hits(event: str, **kwargs) -> None:
    if event == "/jax/compilation_cache/cache_hits":
        _HITS[0] += 1


@functools.cache
def _listen_for_hits() -> None:
    jax.monitoring.register_event_listener(_count_hits)


def _compile_fresh(lowered):
    """(executable, whether XLA compiled it here) for a lowered program.

    An executable that JAX read back from its persistent cache serialises without its
    machine code (a run of it in another process fails: "Function ... not found"), so
    only freshly compiled ones are written. JAX's cache can hold a store program only
    when the store lost its file (the program's name carries its store key).
    """
    _listen_for_hits()
    before = _HITS[0]
    executable = lowered.compile()
    return executable, _HITS[0] == before


def _unstorable(lowered, fresh: bool) -> str:
    """Why this compiled program cannot be written to the store ("" if it can)."""
    if not fresh:
        return "read from JAX's cache (its machine code does not serialise)"
    if any(_is_key(out) for out in jax.tree.leaves(lowered.out_info)):
        return "PRNG key output"
    if "callback" in lowered.as_text():
        return "host callback (a Python function no other process has)"
    return ""


@functools.cache
def _prepare_custom_calls() -> None:
    """Set up the kernels that programs call outside XLA before running one read back.

    JAX initialises its LAPACK kernels (Cholesky, eigh, ... on the CPU) when it lowers
    a program that uses them; an executable read back is not lowered, and calling its
    LAPACK kernels uninitialised crashes the process. Lowering one small Cholesky
    program, once per process, initialises them all.
    """
    jax.jit(jnp.linalg.cholesky).lower(np.ones((1, 1)))


def _storable(fun) -> bool:
    """A module-level function, in one process on one device, with jit on."""
    return (
        "<" not in getattr(fun, "__qualname__", "<")  # nested functions and lambdas close over state
        and not jax.config.jax_disable_jit
        and jax.process_count() == 1
        and jax.device_count() == 1
    )


def _is_key(x) -> bool:
    """Whether `x` (an array or its shape) is a typed PRNG key."""
    dtype = getattr(x, "dtype", None)
    return dtype is not None and jax.dtypes.issubdtype(dtype, jax.dtypes.prng_key)


def _key_impl(x) -> str | None:
    """The PRNG implementation's name if `x` is a typed key array, else None."""
    return str(jax.random.key_impl(x)) if _is_key(x) else None


def _raw(x, impl: str | None):
    """A key array's raw data (`impl` its implementation), anything else as it is."""
    return x if impl is None else jax.random.key_data(x)


def _typed(x, impl: str | None):
    """`_raw`'s inverse inside the program."""
    return x if impl is None else jax.random.wrap_key_data(x, impl=impl)


@functools.cache
def _keyed_config() -> tuple[str, ...]:
    """Names of the JAX options that key a program (all but caching and logging)."""
    return tuple(
        name for name in sorted(jax.config.values) if not any(part in name for part in _UNKEYED_CONFIG)
    )


def _config_values() -> tuple:
    values = jax.config.values  # (a new dict at each access)
    return tuple(values[name] for name in _keyed_config())


@functools.cache
def _world() -> bytes:
    """Digest of the package's files, the libraries' versions, $XLA_FLAGS, backend and CPU."""
    h = hashlib.sha256()
    package = Path(__file__).parent
    for path in sorted(package.rglob("*")):
        if path.is_file() and "__pycache__" not in path.parts:
            h.update(str(path.relative_to(package)).encode() + b"\0" + _file_digest(path))
    for name in LIBRARIES:
        try:
            h.update(f"{name}={importlib.metadata.version(name)};".encode())
        except importlib.metadata.PackageNotFoundError:
            h.update(f"{name}=none;".encode())
    device = jax.devices()[0]
    h.update(
        repr((sys.version, platform.machine(), platform.processor(), os.environ.get("XLA_FLAGS"),
              device.platform, device.device_kind, device.client.platform_version,
              _cpu_model_and_flags())).encode()
    )  # fmt: skip
    return h.digest()


def _file_digest(path: Path) -> bytes:
    """A package file's digest; for Python source, of its syntax tree without docstrings.

    Comments, docstrings and layout change no program, so editing them keeps the stored
    programs (line numbers appear only in a program's debug metadata). Anything else in a
    module (code, constants, string literals that are not docstrings) changes the digest.
    A file that does not parse is taken byte for byte.
    """
    data = path.read_bytes()
    if path.suffix != ".py":
        return hashlib.sha256(data).digest()
    try:
        tree = ast.parse(data)
    except (SyntaxError, ValueError):
        return hashlib.sha256(data).digest()
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if (
            isinstance(node, ast.Module | ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef)
            and body
            and isinstance(body[0], ast.Expr)
            and isinstance(body[0].value, ast.Constant)
            and isinstance(body[0].value.value, str)
        ):
            node.body = body[1:] or [ast.Pass()]
    return hashlib.sha256(ast.dump(tree, include_attributes=False).encode()).digest()


def _cpu_model_and_flags() -> str:
    """The host CPU's model name and instruction-set flags (Linux; elsewhere what platform says)."""
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return platform.processor()
    wanted = ("model name", "flags", "Features", "CPU implementer", "CPU part")
    lines = [ln for ln in text.splitlines() if ln.split(":")[0].strip() in wanted]
    return "\n".join(dict.fromkeys(lines))  # one copy of each distinct line (all cores alike)
