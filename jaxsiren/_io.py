"""Atomic file writes: a file the user asked for appears complete or not at all.

Under `jax.distributed` every process runs the same program and only process 0 writes:
the others skip the write (they hold the same, gathered, results).
"""

import os
import tempfile
from pathlib import Path

import jax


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
