"""Compiled programs kept between processes (`jaxsiren._program_store`, the CLI's cache).

A program read back must compute what the same program traced afresh computes, bit for
bit, without tracing or compiling; a new network, new JAX options or a lost or broken file
must give a program compiled again, never a wrong one. Batches of 8 events on ET with 41
frequencies keep each program small (it compiles without LLVM's passes, `QUICK_BELOW`).
"""

import json
import subprocess
import sys
import textwrap

import jax
import numpy as np
import pytest

import jaxsiren as js
from jaxsiren import _program_store, cli
from jaxsiren._compile import jit
from jaxsiren.analysis.inference import subset_errors

EVENTS = 8


@pytest.fixture(scope="module")
def events(pool_with_z):
    z, pool = pool_with_z
    return z[:EVENTS], jax.tree.map(lambda x: x[:EVENTS], pool)


def _numbers(events, cosmo, net):
    """SNRs, Fisher matrices and subset errors (a program with a PRNG key and a Cholesky
    factorisation, a LAPACK call) of `events`, as nested lists."""
    z, ev = events
    sub = subset_errors(jax.random.key(2), cosmo, z, np.full(EVENTS, 50.0), sizes=(4, 8), n_resample=3)
    return [np.asarray(x).tolist() for x in (js.snr(ev, net), js.fisher_matrix(ev, net), sub.sigmas)]


LOAD = textwrap.dedent(
    """
    import json, sys
    import jax
    jax.config.update("jax_enable_x64", True)
    import numpy as np
    import jaxsiren as js
    from jaxsiren import _program_store
    from jaxsiren.analysis.inference import subset_errors
    traced = []
    jax.monitoring.register_event_duration_secs_listener(
        lambda event, secs, **kw: traced.append(event) if event.endswith("jaxpr_trace_duration") else None)
    arrays = {k: np.asarray(v) for k, v in json.loads(sys.argv[2]).items()}
    cosmo = js.FlatLambdaCDM(H0=67.8, Om=0.308)
    net = js.network("ET", n_freq=41)
    ev = js.SourceParams(**{k: v for k, v in arrays.items() if k != "z"})
    with _program_store.program_store(sys.argv[1]) as store:
        sub = subset_errors(jax.random.key(2), cosmo, arrays["z"], np.full(len(arrays["z"]), 50.0),
                               sizes=(4, 8), n_resample=3)
        out = [np.asarray(x).tolist() for x in (js.snr(ev, net), js.fisher_matrix(ev, net), sub.sigmas)]
    print(json.dumps({"numbers": out, "loaded": store.loaded, "stored": store.stored, "traced": len(traced)}))
    """
)


def test_a_fresh_process_reads_the_programs_back_and_gets_the_same_numbers(events, cosmo, tmp_path):
    net = js.network("ET", n_freq=41)
    plain = _numbers(events, cosmo, net)  # no store: the programs as every library call makes them
    with _program_store.program_store(tmp_path) as store:
        stored = _numbers(events, cosmo, net)
    assert stored == plain and store.stored >= 3 and store.loaded == 0, store.skipped
    z, ev = events
    given = [k for k in ev.__dataclass_fields__ if getattr(ev, k) is not None]  # spins, tides: None
    arrays = {"z": z.tolist(), **{k: np.asarray(getattr(ev, k)).tolist() for k in given}}
    run = subprocess.run(
        [sys.executable, "-c", LOAD, str(tmp_path), json.dumps(arrays)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr[-3000:]  # (an uninitialised LAPACK kernel crashes it)
    res = json.loads(run.stdout.strip().splitlines()[-1])
    # Bit for bit (the JSON keeps every digit of a float64), from executables read back:
    # the stored programs are traced nowhere in the new process.
    assert res["numbers"] == plain
    assert res["loaded"] == store.stored and res["stored"] == 0
    assert res["traced"] <= 6, res  # eager helpers only (key creation, host copies), no program


def test_the_key_sees_the_network_and_jax_options(events, cosmo, tmp_path):
    _, ev = events
    with _program_store.program_store(tmp_path) as store:
        a = np.asarray(js.snr(ev, js.network("ET", n_freq=41)))
        again = np.asarray(js.snr(ev, js.network("ET", n_freq=41)))  # the same program: in memory
        assert store.stored == 1 and len(list(tmp_path.glob("*.bin"))) == 1
        np.asarray(js.snr(ev, js.network("ET", n_freq=33)))  # another grid: another program
        assert store.stored == 2
        with jax.default_matmul_precision("highest"):  # a JAX option a trace reads
            b = np.asarray(js.snr(ev, js.network("ET", n_freq=41)))
        assert store.stored == 3 and len(list(tmp_path.glob("*.bin"))) == 3
    np.testing.assert_array_equal(a, again)
    np.testing.assert_array_equal(a, b)  # (no matrix products in the SNR: the same numbers)


def test_a_lost_or_broken_file_is_compiled_again(events, cosmo, tmp_path):
    """With JAX's own cache on (the CLI's `compile_cache`), a program whose store file is
    gone is read from JAX's cache; such an executable serialises without its machine code,
    so it must not be written. A file that does not unpickle is compiled again."""
    _, ev = events
    net = js.network("ET", n_freq=41)
    with cli.compile_cache(tmp_path):
        first = np.asarray(js.snr(ev, net))
    (path,) = (tmp_path / "programs").glob("*.bin")
    path.unlink()
    with cli.compile_cache(tmp_path):
        store = _program_store.active_store()
        lost = np.asarray(js.snr(ev, net))
    assert store.stored == 0 and any("JAX's cache" in why for why in store.skipped), store.skipped
    assert not path.exists()
    path.write_bytes(b"not a program")
    with cli.compile_cache(tmp_path):
        store = _program_store.active_store()
        broken = np.asarray(js.snr(ev, net))
    assert store.loaded == 0
    np.testing.assert_array_equal(first, lost)
    np.testing.assert_array_equal(first, broken)


def test_programs_no_other_process_can_run_are_not_written():
    key = jax.random.key(0)
    with_callback = jax.jit(lambda x: jax.debug.callback(print, x) or x).lower(1.0)
    assert "callback" in _program_store._unstorable(with_callback, fresh=True)
    assert "PRNG" in _program_store._unstorable(jax.jit(jax.random.split).lower(key), fresh=True)
    assert _program_store._unstorable(jax.jit(lambda x: 2 * x).lower(1.0), fresh=True) == ""


@jit
def _with_static_outputs(x, n: int):
    return {"twice": 2 * x, "n": n, "label": "twice"}


def test_non_array_outputs_come_back_as_they_are(tmp_path):
    # As from eqx.filter_jit: a Python int or string among the outputs is not made an array.
    x = np.arange(3.0)
    plain = _with_static_outputs(x, 4)
    for _ in range(2):  # compiled and written, then read back by a new store
        with _program_store.program_store(tmp_path) as store:
            out = _with_static_outputs(x, 4)
        assert out["n"] == 4 and type(out["n"]) is int and out["label"] == "twice"
        np.testing.assert_array_equal(out["twice"], plain["twice"])
    assert store.loaded == 1


def test_only_code_changes_the_digest_of_a_source_file(tmp_path):
    path = tmp_path / "m.py"

    def digest(text):
        path.write_text(text)
        return _program_store._file_digest(path)

    base = digest('"""Doc."""\nX = 1.0  # a comment\n\n\ndef f(x):\n    """Doc."""\n    return X * x\n')
    # Docstrings, comments and blank lines change no program ...
    assert digest('"""Other."""\nX = 1.0\ndef f(x):\n    """Other doc."""\n    return X * x\n') == base
    # ... code, constants and strings that are not docstrings do.
    assert digest('"""Doc."""\nX = 2.0\ndef f(x):\n    return X * x\n') != base
    assert digest('"""Doc."""\nX = 1.0\ndef f(x):\n    return X + x\n') != base
    assert digest('"""Doc."""\nX = 1.0\ndef f(x):\n    y = "text"\n    return X * x\n') != base
