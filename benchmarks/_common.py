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


def emit(record: dict) -> None:
    print(json.dumps({**machine(), **record}))
