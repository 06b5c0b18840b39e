"""Helpers shared by the benchmark scripts: machine description, timing, peak memory."""

import json
import platform
import resource
import time

import jax


def machine() -> dict:
    return {
        "device": str(jax.devices()[0].device_kind),
        "platform": platform.processor() or platform.machine(),
        "jax": jax.__version__,
    }


def timed(fn, *args, repeat: int = 3):
    """(compile+first-call seconds, best-of-`repeat` seconds, result) of `fn(*args)`."""
    t0 = time.perf_counter()
    out = jax.block_until_ready(fn(*args))
    first = time.perf_counter() - t0
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = jax.block_until_ready(fn(*args))
        best = min(best, time.perf_counter() - t0)
    return first - best, best, out


def peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


COMPILE_EVENT = "/jax/core/compile/backend_compile_duration"
"""JAX's monitoring event recorded once per XLA executable its backend compiles."""


def compile_log() -> list[float]:
    """A list that from now on receives the seconds of every XLA compilation in this process
    (its length counts the programs)."""
    seconds: list[float] = []
    jax.monitoring.register_event_duration_secs_listener(
        lambda event, secs, **kw: seconds.append(secs) if event == COMPILE_EVENT else None
    )
    return seconds


def emit(record: dict) -> None:
    print(json.dumps({**machine(), **record}))
