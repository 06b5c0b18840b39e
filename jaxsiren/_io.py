"""Atomic file writes: a file the user asked for appears complete or not at all.

Under `jax.distributed` every process runs the same program and only process 0 writes:
the others skip the write (they hold the same, gathered, results).
"""

import os
import tempfile
from pathlib import Path

import jax
import numpy as np


def atomic_write(path: str | Path, write) -> Path:
    """Call ``write(f)`` on a binary temporary file beside `path`, then rename it into place.

    If `write` raises (or the process is interrupted), `path` keeps its old content and
    the temporary file is removed. On a process other than 0 of a multi-process JAX run,
    nothing is written.
    """
    path = Path(path)
    if jax.process_index() != 0:
        return path
    if path.is_dir():
        raise IsADirectoryError(f"{path} is a directory")
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


def process_0_value(value: int) -> int:
    """`value` as process 0 has it, on every process of a multi-process JAX run (one
    process: `value` itself).

    Resuming from files must take the same branch everywhere (the computation has
    collectives), so process 0 decides from what it sees on disk and the others follow,
    reading what it wrote (`unreadable` says what to raise when they cannot)."""
    if jax.process_count() == 1:
        return value
    from jax.experimental import multihost_utils

    return int(multihost_utils.broadcast_one_to_all(np.int64(value)))


def unreadable(path: Path) -> RuntimeError:
    """The error of a process that cannot read what process 0 wrote at `path`."""
    return RuntimeError(
        f"process {jax.process_index()} cannot read {path}: resuming under jax.distributed "
        "needs the output folder on a shared filesystem"
    )
