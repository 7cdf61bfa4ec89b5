"""The study archive: one tidy netCDF Dataset over an ``eval`` dimension is the state.

One row per evaluation (a point on one cycle: design, baseline, confirmation, optimiser
runs alike): ``key`` (``"<cycle>@<point>"``), ``status`` (``ok``; ``failed``: it raised;
``invalid``: physically invalid, kept out of fits), ``message``, ``role``, ``round``,
``cycle``, ``elapsed_s``, one variable per design variable (``hcu.p_threshold``, with
``units`` and the box as ``valid_min``/``valid_max``) and per metric (``h2_consumed_g``
in g). Kinds add results over their own dimensions (``rounds``, ``term``). Every numeric
variable has CF ``units``; the study file is the ``study_toml`` attribute.

Writes: each finished evaluation is one small JSON file in ``<archive>.parts/`` (O(1) per
evaluation, atomic rename; the record as it is, floats written exactly: a journal only
this module reads, so JSON rather than a one-row netCDF file, which took 96 ms per
evaluation to write against 0.45 ms, 6 s of the parent's CPU in a 63-run study on two
cores shared with its workers; ``.nc`` parts an older version left are still read);
:meth:`Store.consolidate` merges them into the archive
(written to a temporary file, fsynced, renamed) at checkpoints and at the end, then
deletes them, so a kill at any moment loses at most the runs in flight and duplicates
none. Every variable carries an HDF5 ``fletcher32`` checksum: a damaged archive is a
read error, never silently reused. A ``filelock`` advisory lock on ``<archive>.lock``
keeps a second writer out; stale temporaries of killed writers are removed on opening.
"""

from __future__ import annotations

import hashlib
import json
import math
import shutil
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr
from filelock import FileLock, Timeout

from fchv_dae.errors import StudyError
from fchv_dae.files import atomic_write

MARK = "fchv_study_archive"
_SUFFIX_UNITS = (("_g_per_100km", "g/(100 km)"), ("_kmh", "km/h"), ("_km", "km"),
                 ("_g", "g"), ("_w", "W"), ("_J", "J"), ("_s", "s"))


def metric_units(name: str) -> str:
    """Units of a metric from its name's suffix, e.g. ``h2_g_per_100km``: ``g/(100 km)``,
    ``time_in_Cruise_s``: ``s``, ``soc_final``: ``1`` (dimensionless)."""
    return next((u for s, u in _SUFFIX_UNITS if name.endswith(s)), "1")


def now() -> str:
    return datetime.now(UTC).isoformat(timespec="seconds")


def _read(path: Path) -> xr.Dataset:
    try:
        with xr.open_dataset(path, engine="netcdf4", cache=False) as ds:
            return ds.load()
    except (OSError, RuntimeError, ValueError, KeyError) as exc:
        raise StudyError(f"{path}: cannot be read ({type(exc).__name__}: {exc}); it is damaged "
                         f"(checksum or format error): restore it, or delete it (study run "
                         f"--restart) to start over") from None


def _plain(value: Any) -> Any:
    """A numpy scalar in a record as the Python number it holds (for JSON)."""
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"{type(value).__name__} in a study record")


def _read_part(path: Path) -> list[dict]:
    """The records of one part file (JSON; ``.nc`` from an older version)."""
    if path.suffix == ".nc":
        return records_of(_read(path))
    try:
        rec = json.loads(path.read_text())
        if not isinstance(rec, dict) or "key" not in rec:
            raise ValueError("not an evaluation record")
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise StudyError(f"{path}: cannot be read ({type(exc).__name__}: {exc}); it is damaged: "
                         "delete it (its evaluation is run again)") from None
    return [rec]


def load(path: str | Path) -> xr.Dataset:
    """Read and check a study archive (for ``study show`` / ``study plot``)."""
    path = Path(path)
    if not path.is_file():
        raise StudyError(f"{path}: no such archive; run `fchv study run` first")
    ds = _read(path)
    if ds.attrs.get(MARK) != 1 or "status" not in ds or "key" not in ds:
        raise StudyError(f"{path}: not a study archive (no {MARK} attribute or status "
                         f"variable); give a file written by `fchv study run`")
    return ds


def to_dataset(records: list[dict], var_attrs: dict[str, dict], results: dict | None = None,
               attrs: dict | None = None) -> xr.Dataset:
    """The tidy Dataset of evaluation records (and a kind's results)."""
    data: dict[str, Any] = {k: ("eval", np.array([r[k] for r in records], dtype=object),
                                {"long_name": k})
                            for k in ("key", "status", "message", "role", "cycle")}
    data["round"] = ("eval", np.array([r["round"] for r in records], dtype=np.int32),
                     {"units": "1", "long_name": "round that first asked for the evaluation"})
    data["elapsed_s"] = ("eval", np.array([r["elapsed_s"] for r in records], dtype=float),
                         {"units": "s", "long_name": "wall time of the evaluation"})
    for p, a in var_attrs.items():
        data[p] = ("eval", np.array([r["x"].get(p, math.nan) for r in records], dtype=float),
                   {**a, "design_variable": 1})
    for m in sorted({m for r in records for m in r["metrics"]}):
        data[m] = ("eval", np.array([r["metrics"].get(m, math.nan) for r in records], float),
                   {"units": metric_units(m), "long_name": m, "metric": 1})
    return xr.Dataset(data, attrs={MARK: 1, "Conventions": "CF-1.10", **(attrs or {})}
                      ).assign(results or {})


def records_of(ds: xr.Dataset) -> list[dict]:
    xs = [v for v in ds.data_vars if ds[v].attrs.get("design_variable") == 1]
    ms = [v for v in ds.data_vars if ds[v].attrs.get("metric") == 1]
    v = {k: ds[k].values for k in ds.data_vars if "eval" in ds[k].dims}
    return [{k: str(v[k][i]) for k in ("key", "status", "message", "role", "cycle")}
            | {"round": int(v["round"][i]), "elapsed_s": float(v["elapsed_s"][i]),
               "x": {p: float(v[p][i]) for p in xs if math.isfinite(v[p][i])},
               "metrics": {m: float(v[m][i]) for m in ms if not np.isnan(v[m][i])
                           or v["status"][i] == "invalid"}} for i in range(len(v["key"]))]


def _write(ds: xr.Dataset, path: Path, fsync: bool) -> None:
    from fchv_dae.core.results import cf_complete

    ds = cf_complete(ds.copy(deep=False))  # CF history, date_created, long_name everywhere
    enc = {v: {"fletcher32": True} for v in ds.data_vars}
    atomic_write(path, lambda tmp: ds.to_netcdf(tmp, engine="netcdf4", encoding=enc), fsync=fsync)


class Store:
    """The archive of one study run (a context manager holding the lock)."""

    def __init__(self, path: str | Path, study_toml: str, var_attrs: dict[str, dict],
                 restart: bool = False, retry_failed: bool = False):
        self.path = Path(path)
        if not self.path.parent.is_dir():
            raise StudyError(f"--out {str(self.path)!r}: folder {str(self.path.parent)!r} "
                             f"does not exist; create it first")
        if self.path.suffix != ".nc":
            raise StudyError(f"--out {str(self.path)!r}: the archive must end in .nc")
        self.parts = Path(f"{self.path}.parts")
        self.study_toml, self.var_attrs = study_toml, var_attrs
        self.lock = FileLock(f"{self.path}.lock")
        try:
            self.lock.acquire(timeout=0)
        except Timeout:
            raise StudyError(f"{self.path}: another `fchv study run` is writing it (lock "
                             f"{self.lock.lock_file} held); wait for it to end or choose "
                             f"another --out") from None
        try:
            self._open(restart, retry_failed)
        except BaseException:
            self.lock.release()
            raise

    def _open(self, restart: bool, retry_failed: bool) -> None:
        stem, ext = self.path.stem, self.path.suffix
        for stale in [*self.path.parent.glob(f".{stem}.*.tmp{ext}"), *self.parts.glob(".*.tmp*")]:
            stale.unlink(missing_ok=True)
        self.records: dict[str, dict] = {}
        self.results: dict[str, xr.DataArray] = {}
        self.attrs = {"study_toml": self.study_toml, "created": now()}
        self.dirty = False
        if restart:
            self.path.unlink(missing_ok=True)
            shutil.rmtree(self.parts, ignore_errors=True)
        if self.path.exists():
            old = load(self.path)
            if old.attrs.get("study_toml") != self.study_toml:
                raise StudyError(f"{self.path}: holds a different study definition; run with "
                                 f"--restart to discard it, or choose another --out")
            self.records = {r["key"]: r for r in records_of(old)}
            self.results = {k: old[k] for k in old.data_vars if "eval" not in old[k].dims}
            self.attrs = {k: v for k, v in old.attrs.items() if k not in (MARK, "Conventions")}
        parts = [*self.parts.glob("*.json"), *self.parts.glob("*.nc")]  # (.nc: older)
        for part in sorted(p for p in parts if not p.name.startswith(".")):
            for r in _read_part(part):
                if r["key"] not in self.records:
                    self.records[r["key"]] = r
                    self.dirty = True
        if retry_failed:
            self.records = {k: r for k, r in self.records.items() if r["status"] != "failed"}
            self.dirty = True

    def __enter__(self) -> Store:
        return self

    def __exit__(self, *exc: Any) -> None:
        try:
            self.consolidate()
        finally:
            self.lock.release()

    def add(self, rec: dict) -> None:
        """Record one finished evaluation (one small file; O(1))."""
        self.parts.mkdir(exist_ok=True)
        name = hashlib.sha1(rec["key"].encode()).hexdigest()[:20]
        text = json.dumps(rec, sort_keys=True, default=_plain)
        atomic_write(self.parts / f"{name}.json", lambda tmp: Path(tmp).write_text(text),
                     fsync=False)
        self.records[rec["key"]] = rec
        self.dirty = True

    def put(self, name: str, da: xr.DataArray) -> None:
        """Store a kind's result (rewritten at the next checkpoint only if changed)."""
        old = self.results.get(name)
        if old is None or not (old.equals(da) and old.attrs == da.attrs):
            self.results[name] = da
            self.dirty = True

    def set_attr(self, name: str, value: Any) -> None:
        if self.attrs.get(name) != value:
            self.attrs[name] = value
            self.dirty = True

    def dataset(self) -> xr.Dataset:
        return to_dataset(list(self.records.values()), self.var_attrs, self.results, self.attrs)

    def consolidate(self) -> None:
        """Merge the finished evaluations into the archive, atomically; drop the parts."""
        if not self.dirty:
            return
        self.attrs["updated"] = now()
        _write(self.dataset(), self.path, fsync=True)
        shutil.rmtree(self.parts, ignore_errors=True)
        self.dirty = False
