"""Catalog files: CSV (one row per event, units in the column names) and .npz, atomically.

The first line of a CSV is ``# {metadata}`` as JSON; an .npz holds the metadata as a JSON
string beside one array per column. Columns a catalog written by an earlier version lacks
are read as the earlier version meant them (`OPTIONAL_COLUMNS`); the sky-area column is
written only by catalogs that have one (`Catalog.omega90`), and so are the spins' and tides'.
"""

import csv
import io
import json
from pathlib import Path

import numpy as np

from jaxsiren._io import atomic_write
from jaxsiren.gw.duty_cycle import ALL_ON
from jaxsiren.sirens.catalog import COLUMNS, FORMAT, OPTIONAL_COLUMNS, SKY_COLUMN, SPIN_TIDE_COLUMNS, Catalog


def write_catalog(cat: Catalog, path: str | Path) -> Path:
    """Write `cat` as CSV (``.csv``) or numpy archive (``.npz``), atomically."""
    path = Path(path)
    meta = {**cat.metadata, "n_drawn": cat.n_drawn, "n_events": len(cat)}
    arrays = cat.columns()
    if path.suffix == ".npz":

        def write(f):
            np.savez(f, metadata=np.array(json.dumps(meta)), **arrays)

        return atomic_write(path, write)
    if path.suffix != ".csv":
        raise ValueError(f"catalog files end in .csv or .npz, got {path.name!r}")
    text = io.StringIO()
    text.write(f"# {json.dumps(meta, sort_keys=True)}\n")
    w = csv.writer(text, lineterminator="\n")
    w.writerow(arrays)
    integer = [name in ("index", "detectors_on") for name in arrays]
    for row in zip(*arrays.values(), strict=True):
        w.writerow([str(int(x)) if whole else repr(float(x)) for whole, x in zip(integer, row, strict=True)])
    return atomic_write(path, lambda f: f.write(text.getvalue().encode()))


def read_catalog(path: str | Path) -> Catalog:
    """Read a catalog written by `write_catalog` (CSV or .npz); a clear error if malformed."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no catalog file at {path}")
    names = (*COLUMNS, SKY_COLUMN, *SPIN_TIDE_COLUMNS)
    try:
        if path.suffix == ".npz":
            with np.load(path, allow_pickle=False) as data:
                meta = json.loads(str(data["metadata"]))
                present = {name: np.asarray(data[name]) for name in names if name in data}
        elif path.suffix == ".csv":
            lines = path.read_text().splitlines()
            if not lines or not lines[0].startswith("# "):
                raise ValueError("first line must be the '# {metadata}' header")
            meta = json.loads(lines[0][2:])
            rows = list(csv.reader(lines[1:]))
            header, body = rows[0], rows[1:]
            table = np.array(body, dtype=float).reshape(len(body), len(header))
            present = {name: table[:, header.index(name)] for name in names if name in header}
            for name in ("index", "detectors_on"):
                if name in present:
                    present[name] = present[name].astype(np.int64)
        else:
            raise ValueError("catalog files end in .csv or .npz")
    except (ValueError, KeyError, json.JSONDecodeError, IndexError, OSError) as exc:
        raise ValueError(f"malformed catalog {path}: {exc}") from None
    missing = [c for c in COLUMNS if c not in present and c not in OPTIONAL_COLUMNS]
    if missing:
        raise ValueError(f"malformed catalog {path}: missing columns {missing}")
    n = present["z"].shape[0]
    earlier = {"detectors_on": np.full(n, ALL_ON, dtype=np.int64)}  # before duty cycles: all on
    arrays = {field: present.get(name, earlier.get(name, np.zeros(n))) for name, field in COLUMNS.items()}
    if meta.get("format") != FORMAT:
        raise ValueError(f"malformed catalog {path}: format {meta.get('format')!r}, expected {FORMAT!r}")
    n_drawn = int(meta.pop("n_drawn"))
    meta.pop("n_events", None)
    extra = {f: present[f] for f in SPIN_TIDE_COLUMNS if f in present}
    return Catalog(**arrays, n_drawn=n_drawn, metadata=meta, omega90=present.get(SKY_COLUMN), **extra)


__all__ = ["read_catalog", "write_catalog"]
