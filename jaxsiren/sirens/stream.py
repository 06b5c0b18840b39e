"""Catalogs too large for memory: simulated part by part, streamed to disk, resumable.

A streamed catalog is a folder::

    OUT/index.json          format, settings, and the finished parts (written last)
    OUT/part-00000/z.npy    one .npy per column (the `Catalog` columns), one folder per part
    ...

Part p holds `part_size` detected events (the last part the remainder) drawn by
`simulate_catalog` from ``fold_in(key, p)``: a part depends on the settings and its number
only. Each part folder is written beside its final name and renamed into place, and the
index is rewritten atomically after it, so an interrupted run leaves only complete parts
listed. Run again with the same settings and it continues from the first part not
listed, giving the folder an uninterrupted run would have (bit for bit). Memory is that of
one part, whatever the total.

`open_stream` reads it back lazily: columns are memory-mapped, parts are iterated one at
a time, and `to_catalog` joins them when they fit.
"""

import dataclasses
import json
import os
import shutil
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path

import jax
import numpy as np

from jaxsiren._io import atomic_write, process_0_value, unreadable
from jaxsiren.sirens.catalog import COLUMNS, SKY_COLUMN, SPIN_TIDE_COLUMNS, Catalog, simulate_catalog

FORMAT = "jaxsiren-stream-1"
INDEX = "index.json"
DEFAULT_PART_SIZE = 100_000


def _part_name(p: int) -> str:
    return f"part-{p:05d}"


def _read_index(out: Path) -> dict | None:
    path = out / INDEX
    if not path.is_file():
        return None
    try:
        index = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ValueError(f"malformed stream index {path}: {exc}") from None
    if not isinstance(index, dict) or index.get("format") != FORMAT:
        raise ValueError(f"{path} is not a {FORMAT} index")
    return index


def _write_part(out: Path, p: int, cat: Catalog) -> dict:
    """Write part `p`'s columns into a temporary folder, then rename it into place."""
    final = out / _part_name(p)
    tmp = Path(tempfile.mkdtemp(dir=out, prefix=f".{final.name}.", suffix=".tmp"))
    try:
        for name, column in cat.columns().items():
            np.save(tmp / f"{name}.npy", np.ascontiguousarray(column), allow_pickle=False)
        if final.exists():  # a stale part of an unlisted earlier attempt
            shutil.rmtree(final)
        os.replace(tmp, final)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp)
    return {"name": final.name, "n_events": len(cat), "n_drawn": int(cat.n_drawn)}


def stream_catalog(
    out: str | Path,
    key,
    *,
    n_events: int,
    part_size: int = DEFAULT_PART_SIZE,
    settings: dict | None = None,
    progress: Callable[[int, int], None] | None = None,
    **simulate,
) -> "StreamedCatalog":
    """Simulate `n_events` detected events into the folder `out`, part by part.

    `simulate` are `simulate_catalog`'s keyword arguments (network, population, prior,
    cosmo, snr_threshold, ...); `settings` is a JSON-able description of them (e.g. the
    configuration) kept in the index, with `key`, `n_events` and `part_size`: a folder made
    with other settings is refused rather than mixed. `progress(n_detected, n_drawn)` is
    called as events accumulate. Under `jax.distributed` every process computes and only
    process 0 writes (each part's SNRs and Fisher matrices are sharded over the processes).
    """
    if n_events < 1:
        raise ValueError(f"n_events must be >= 1, got {n_events}")
    if part_size < 1:
        raise ValueError(f"part_size must be >= 1, got {part_size}")
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise NotADirectoryError(f"stream output {out} is a file")
    key_data = np.asarray(jax.random.key_data(key)).tolist()
    fingerprint = {
        "key": key_data,
        "n_events": int(n_events),
        "part_size": int(part_size),
        "settings": settings,
    }
    index = _read_index(out)
    if index is not None and index["fingerprint"] != fingerprint:
        raise ValueError(f"{out} holds a stream made with other settings; remove it or choose another folder")
    parts = [] if index is None else list(index["parts"])
    # Under jax.distributed every process resumes from the parts process 0 has finished.
    n_done = process_0_value(len(parts))
    if n_done > len(parts):
        raise unreadable(out / INDEX)
    parts = parts[:n_done]
    out.mkdir(parents=True, exist_ok=True)
    n_parts = -(-n_events // part_size)
    done = sum(q["n_events"] for q in parts)
    drawn = sum(q["n_drawn"] for q in parts)
    if progress is not None:
        progress(done, drawn)
    for p in range(len(parts), n_parts):
        size = min(part_size, n_events - p * part_size)
        base = (done, drawn)
        cat = simulate_catalog(
            jax.random.fold_in(key, p),
            n_events=size,
            progress=None if progress is None else (lambda n, d, b=base: progress(b[0] + n, b[1] + d)),
            **simulate,
        )
        if jax.process_index() == 0:
            parts.append(_write_part(out, p, cat))
        else:
            parts.append({"name": _part_name(p), "n_events": len(cat), "n_drawn": int(cat.n_drawn)})
        done, drawn = done + len(cat), drawn + int(cat.n_drawn)
        index = {
            "format": FORMAT,
            "fingerprint": fingerprint,
            "metadata": cat.metadata,
            "parts": parts,
            "complete": len(parts) == n_parts,
        }
        text = json.dumps(index, indent=1, sort_keys=True)
        atomic_write(out / INDEX, lambda f, t=text: f.write(t.encode()))
    # The index as written (every process holds it; under jax.distributed only process 0
    # wrote it, and another may not see the file yet).
    return StreamedCatalog(out, index)


@dataclasses.dataclass(frozen=True)
class StreamedCatalog:
    """A streamed catalog folder, read lazily (see the module docstring)."""

    path: Path
    index: dict

    def __len__(self) -> int:
        return sum(p["n_events"] for p in self.index["parts"])

    @property
    def complete(self) -> bool:
        return bool(self.index["complete"])

    @property
    def n_drawn(self) -> int:
        return sum(p["n_drawn"] for p in self.index["parts"])

    @property
    def acceptance_rate(self) -> float:
        """Detected over drawn, over all parts."""
        return len(self) / self.n_drawn

    @property
    def metadata(self) -> dict:
        return self.index["metadata"]

    def column(self, field: str) -> np.ndarray:
        """One column over all parts (a `Catalog` field name, e.g. "z" or "sigma_tot").

        The parts are memory-mapped; the concatenation is one array of N values (8 MB per
        10^6 events)."""
        names = {**{f: n for n, f in COLUMNS.items()}, "omega90": SKY_COLUMN}
        names.update((f, f) for f in self.spin_tide_fields)
        if field not in names:
            raise ValueError(f"unknown column {field!r}; one of {sorted(names)}")
        if field == "omega90" and not self.has_sky_areas:
            raise ValueError("this catalog has no sky areas: simulate it with sky_areas = true")
        return np.concatenate([self._load(p["name"], names[field]) for p in self.index["parts"]])

    @property
    def spin_tide_fields(self) -> tuple[str, ...]:
        """The spin and tide columns the parts hold (those the population draws)."""
        parts = self.index["parts"]
        return tuple(
            f for f in SPIN_TIDE_COLUMNS if parts and (self.path / parts[0]["name"] / f"{f}.npy").is_file()
        )

    @property
    def has_sky_areas(self) -> bool:
        """Whether the parts hold the 90% sky-area column (``sky_areas = true``)."""
        return bool(self.metadata.get("sky_areas", False))

    def _load(self, part: str, name: str) -> np.ndarray:
        path = self.path / part / f"{name}.npy"
        try:
            return np.load(path, mmap_mode="r", allow_pickle=False)
        except (OSError, ValueError) as exc:
            raise ValueError(f"malformed stream part {path}: {exc}") from None

    def parts(self) -> Iterator[Catalog]:
        """The parts as `Catalog`s, one at a time (memory-mapped columns)."""
        for p in self.index["parts"]:
            arrays = {field: self._load(p["name"], name) for name, field in COLUMNS.items()}
            sky = self._load(p["name"], SKY_COLUMN) if self.has_sky_areas else None
            extra = {f: self._load(p["name"], f) for f in self.spin_tide_fields}
            yield Catalog(**arrays, n_drawn=p["n_drawn"], metadata=self.metadata, omega90=sky, **extra)

    def to_catalog(self) -> Catalog:
        """All parts joined into one in-memory `Catalog` (n_drawn summed over parts)."""
        arrays = {field: self.column(field) for field in COLUMNS.values()}
        sky = self.column("omega90") if self.has_sky_areas else None
        extra = {f: self.column(f) for f in self.spin_tide_fields}
        return Catalog(**arrays, n_drawn=self.n_drawn, metadata=self.metadata, omega90=sky, **extra)


def open_stream(path: str | Path) -> StreamedCatalog:
    """Open a folder written by `stream_catalog` (finished or not)."""
    path = Path(path)
    index = _read_index(path)
    if index is None:
        raise FileNotFoundError(f"no streamed catalog at {path} (no {INDEX})")
    return StreamedCatalog(path, index)


__all__ = ["DEFAULT_PART_SIZE", "StreamedCatalog", "open_stream", "stream_catalog"]
