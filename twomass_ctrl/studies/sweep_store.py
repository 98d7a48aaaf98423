"""A sweep's store on disk.

The store is a folder of Parquet files (``part-<first run>-<label>.parquet``,
one per finished chunk, each written whole and renamed into place) beside a
``sweep.json`` that records the sweep's definition. Parquet because the
result is a table of typed columns, appended by files, read by pandas,
pyarrow and dask alike; zarr's chunked n-d arrays fit fields, not records.
A store made by another definition is refused (the differing keys named),
so two sweeps are never mixed.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from .._version import __version__
from ..core.files import atomic_write, remove_leftovers

__all__ = ["read_store"]


def _param_hash(params) -> str:
    text = json.dumps({k: float(v).hex() for k, v in sorted(params.items())})
    return hashlib.sha256(text.encode()).hexdigest()[:16]


# -------------------------------------------------------------------- store
# PLR0913: the fields of a sweep's definition, as sweep() takes them
def _definition(loops, fingerprints, scenario, space, n, sampler, seed,  # noqa: PLR0913
                metrics, solver):
    return {
        "twomass_ctrl": __version__,
        # the fingerprint holds what the name and params do not (the
        # sample period, a smoothing, a sensor, a block): a store or a
        # worker's compiled runner is never reused for another loop
        "controllers": {c: {"name": loop.name,
                            "params": {k: repr(v) for k, v in
                                       sorted(loop.params.items())},
                            "fingerprint": fingerprints[c]}
                        for c, loop in loops.items()},
        "scenario": {"name": scenario.name, "t_final": scenario.t_final,
                     "dt": scenario.dt,
                     "params": {k: repr(v) for k, v in
                                sorted(scenario.params.items())}},
        "space": {k: d.spec() for k, d in space.items()}, "n": n,
        "sampler": sampler, "seed": seed,
        "metrics": [m if isinstance(m, str) else
                    getattr(m, "__name__", "metric") for m in metrics],
        "solver": solver,
    }


class _Store:
    """A folder of Parquet chunks and the sweep's definition."""

    def __init__(self, path, definition):
        self.path = Path(path)
        self.definition = definition

    def open(self, resume):
        meta = self.path / "sweep.json"
        remove_leftovers(self.path)
        if self.path.exists() and not self.path.is_dir():
            raise ValueError(f"store {self.path}: exists and is not a "
                             "folder")
        if meta.exists():
            try:
                old = json.loads(meta.read_text())
            except (OSError, json.JSONDecodeError) as err:
                raise ValueError(f"store {self.path}: sweep.json cannot be "
                                 f"read ({err}); refusing to touch it") \
                    from None
            if old != self.definition:
                diff = sorted(k for k in set(old) | set(self.definition)
                              if old.get(k) != self.definition.get(k))
                raise ValueError(
                    f"store {self.path} belongs to a different sweep "
                    f"(differs in {', '.join(diff)}); use another store or "
                    "the same definition")
            if not resume and self.parts():
                raise ValueError(
                    f"store {self.path} already holds runs of this sweep; "
                    "pass resume=True (--resume) to run only the missing "
                    "ones, or use another store")
        else:
            if self.path.exists() and any(self.path.iterdir()):
                raise ValueError(f"store {self.path}: a folder with other "
                                 "files and no sweep.json; give an empty or "
                                 "new folder")
            self.path.mkdir(parents=True, exist_ok=True)
            atomic_write(meta, json.dumps(self.definition, indent=1),
                         "sweep store")

    def parts(self):
        return sorted(self.path.glob("part-*.parquet"))

    def read(self):
        import pyarrow.parquet as pq
        rows = []
        for p in self.parts():
            rows.extend(pq.read_table(p).to_pylist())
        return rows

    def write(self, rows):
        import pyarrow as pa
        import pyarrow.parquet as pq
        clean = [{k: v for k, v in r.items() if k != "_trace"} for r in rows]
        table = pa.Table.from_pylist(clean)
        first = min(r["run"] for r in rows)
        label = str(rows[0]["controller"])
        # readable, and injective in the label ('smc-x' and 'smc_x' would
        # read alike): the label's hash decides
        tag = "".join(ch if ch.isalnum() else "_" for ch in label)[:40]
        digest = hashlib.sha256(label.encode()).hexdigest()[:12]
        final = self.path / f"part-{first:09d}-{tag}-{digest}.parquet"
        buf = pa.BufferOutputStream()
        pq.write_table(table, buf)
        # whole or not at all, registered while it is written: a killed
        # or full-disk write leaves no part, and its temporary is removed
        # by the next open
        atomic_write(final, buf.getvalue().to_pybytes(), "sweep store part")


def read_store(path) -> list:
    """The rows a sweep store holds (for analysis without running again:
    ``SweepResult(read_store(path), ...)`` or ``pandas.DataFrame``)."""
    path = Path(path)
    if not (path / "sweep.json").is_file():
        raise ValueError(f"{path} is not a sweep store (no sweep.json)")
    return _Store(path, None).read()
