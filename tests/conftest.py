"""Test configuration: float64 on (the library never does it), shared objects built once.

JAX starts, with float64 on, in `pytest_configure` of every process that runs tests (before
any test module or jaxsiren is imported); the xdist controller, which only hands tests to
its workers, never imports it.

Tests that call the CLI in process turn on its compilation cache; it goes to a fresh
folder of this run (removed at the end), never the user's ~/.cache, so a run here is the
cold run CI makes and leaves nothing behind.
"""

import contextlib
import os
import shutil
import tempfile

import pytest

COMPILE_EVENT = "/jax/core/compile/backend_compile_duration"
"""JAX's monitoring event recorded once per XLA executable its backend compiles."""
_COMPILES: list[str] = []


def _start_jax() -> None:
    """float64 on before jaxsiren is imported, and every backend compile counted."""
    import jax

    jax.config.update("jax_enable_x64", True)
    jax.monitoring.register_event_duration_secs_listener(
        lambda event, secs, **kw: _COMPILES.append(event) if event == COMPILE_EVENT else None
    )


def _runs_no_tests(config) -> bool:
    """The xdist controller: it hands the tests to its workers and imports no JAX (2.3 s on
    this 2-core VM, before the workers start)."""
    option = config.option
    distributed = getattr(option, "numprocesses", None) and getattr(option, "dist", "no") != "no"
    return bool(distributed) and not hasattr(config, "workerinput")


@pytest.fixture(scope="session")
def count_compiles():
    """``with count_compiles() as n: ...`` then ``n[0]``: executables compiled inside."""

    @contextlib.contextmanager
    def counting():
        start = len(_COMPILES)
        box = []
        yield box
        box.append(len(_COMPILES) - start)

    return counting


def _central_differences(f, x0, rel_step):
    """Central differences of a scalar f at x0, one input at a time, each with the step
    rel_step x |x0_i|: the finite-difference gradient every autodiff check compares to."""
    import numpy as np

    x0 = np.asarray(x0, dtype=float)
    out = np.empty_like(x0)
    for i in range(x0.size):
        h = rel_step * abs(x0[i])
        up, down = x0.copy(), x0.copy()
        up[i] += h
        down[i] -= h
        out[i] = (float(f(up)) - float(f(down))) / (2 * h)
    return out


@pytest.fixture(scope="session")
def central_differences():
    """`_central_differences(f, x0, rel_step)` for the gradient tests."""
    return _central_differences


@pytest.fixture(scope="session")
def cosmo():
    import jaxsiren as js

    return js.FlatLambdaCDM(H0=67.8, Om=0.308)


@pytest.fixture(scope="session")
def net_et():
    import jaxsiren as js

    return js.network("ET")


@pytest.fixture(scope="session")
def net_etce():
    import jaxsiren as js

    return js.network("ET+CE")


@pytest.fixture(scope="session")
def pool_with_z(cosmo):
    """Redshifts and 2,000 BNS events at them (sky, t_c over a sidereal day, near face-on)."""
    import numpy as np

    import jaxsiren as js

    rng = np.random.default_rng(11)
    n = 2000
    z = rng.uniform(0.05, 3.0, n)
    return z, js.SourceParams(
        mc=1.2 * (1 + z),
        eta=np.full(n, 0.2495),
        dl=np.asarray(js.luminosity_distance(cosmo, z)),
        theta=np.arccos(rng.uniform(-1, 1, n)),
        phi=rng.uniform(0, 2 * np.pi, n),
        psi=rng.uniform(0, np.pi, n),
        v=1 - np.abs(rng.normal(0, 0.05, n)),
        tc=rng.uniform(0, 86164.0, n),
        phic=rng.uniform(0, 2 * np.pi, n),
    )


@pytest.fixture(scope="session")
def pool(pool_with_z):
    return pool_with_z[1]


def pytest_configure(config):
    if not _runs_no_tests(config):
        _start_jax()
    if hasattr(config, "workerinput") or "JAXSIREN_CACHE_DIR" in os.environ:
        return  # an xdist worker (the controller set it) or the caller's own choice
    folder = tempfile.mkdtemp(prefix="jaxsiren-tests-cache-")
    config.stash[_CACHE_KEY] = folder
    os.environ["JAXSIREN_CACHE_DIR"] = folder  # workers and subprocesses start after this


SLOWEST_FIRST = ("test_cli.py", "test_scale.py")
"""Files whose tests start fresh Python processes (a reproduce run, a killed and resumed
one; four devices, two processes): ~140 s of the ~410 s the two workers spend. Under ``-n 2 --dist
loadfile`` they go first, to different workers, and the rest fill in behind them
(otherwise xdist orders files by their number of tests, which put these last)."""


def pytest_collection_modifyitems(config, items):
    items.sort(key=lambda item: item.path.name not in SLOWEST_FIRST)  # stable: the rest keep their order


def pytest_unconfigure(config):
    folder = config.stash.get(_CACHE_KEY, None)
    if folder:
        shutil.rmtree(folder, ignore_errors=True)


_CACHE_KEY = pytest.StashKey[str]()
