"""The study archive: one tidy netCDF Dataset over an ``eval`` dimension is the state.

One row per evaluation (a point on one cycle: design, baseline, confirmation, optimiser
runs alike): ``key`` (``"<cycle>@<point>"``), ``status`` (``ok``; ``failed``: it raised;
``invalid``: physically invalid, kept out of fits), ``message``, ``role``, ``round``,
``cycle``, ``elapsed_s``, one variable per design variable (``hcu.p_threshold``, with
``units`` and the box as ``valid_min``/``valid_max``) and per metric (``h2_consumed_g``
in g). Kinds add results over their own dimensions (``rounds``, ``term``). Every numeric
variable has CF ``units``; the study file is the ``study_toml`` attribute.

Writes: each finished evaluation is one small JSON file in ``<archive>.parts/`` (O(1) per
evaluation, atomic rename; the record as it is, floats written exactly, with the
SHA-256 of its text: a journal only this module reads, so JSON rather than a one-row
netCDF file, which took 96 ms per evaluation to write against 0.45 ms, 6 s of the
parent's CPU in a 63-run study on two cores shared with its workers; ``.nc`` parts and
parts without a checksum an older version left are still read);
:meth:`Store.consolidate` merges them into the archive
(written to a temporary file, fsynced, renamed) at checkpoints and at the end, then
deletes them, so a kill at any moment loses at most the runs in flight and duplicates
none. Ctrl-C and SIGTERM wait for the end of a part's write and of a merge
(:func:`fchv_dae.files.atomic_write`).

Checks on read, so that damaged or edited data is refused, never reused:

* the archive carries a SHA-256 of its whole content (``content_sha256``: every
  variable's name, dimensions, type, attributes and values, text ones included, and
  every global attribute; :func:`content_digest`), verified by :func:`load` and on
  resume; HDF5 ``fletcher32`` checksums on every variable stay (they miss text
  variables and attributes: a flipped key or cycle name was read silently). An
  archive of format 1 (an earlier version, no content checksum) is read with a
  :class:`~fchv_dae.errors.StudyWarning`;
* every record, of a part or of the archive, is validated by :class:`Record` (pydantic)
  against the study: required fields, finite numbers or an ``invalid``/``failed``
  status, metric names, the cycle one of the study's, the key agreeing with the cycle
  and the design values, which lie inside the design box; on resume a missing design
  column is an error and the status of every ``ok`` or ``invalid`` run is derived
  again from its metrics and ``[validity]`` (:meth:`Study.judge
  <fchv_dae.study.spec.Study.judge>`);
* a part that fails a check is refused with one line naming it; under
  ``retry_failed`` (``--retry-failed``) it is deleted instead and its evaluation runs
  again.

A ``filelock`` advisory lock on ``<archive>.lock`` keeps a second writer out; the
holder removes the lock file before it releases the lock, and a process that gets the
lock of a file since removed (it opened the name before the removal) sees the name
gone or another file there (filelock's ``on_acquired``), and tries again: two holders
are never both running. Stale temporaries of killed writers are removed on opening.
"""

from __future__ import annotations

import glob
import hashlib
import json
import math
import os
import shutil
import warnings
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr
from filelock import FileLock, Timeout

from fchv_dae.errors import StudyError, StudyWarning
from fchv_dae.files import atomic_write, temp_affixes
from fchv_dae.study.records import _digest, check_record, part_text
from fchv_dae.study.spec import Study

MARK = "fchv_study_archive"
#: Archive format (the value of the :data:`MARK` attribute): 2 has :data:`CHECKSUM`.
FORMAT = 2
#: Global attribute holding the SHA-256 of the archive's content (:func:`content_digest`).
CHECKSUM = "content_sha256"
#: the archive attribute that says whether the study finished (``fchv study show``);
#: an archive of an earlier fchv-dae has none
STATUS = "study_status"
COMPLETE = "complete"
UNFINISHED = "unfinished: interrupted or still running; run the same command to resume"
_SUFFIX_UNITS = (("_g_per_100km", "g/(100 km)"), ("_kmh", "km/h"), ("_km", "km"),
                 ("_g", "g"), ("_w", "W"), ("_J", "J"), ("_s", "s"), ("_pct", "%"))


def metric_units(name: str) -> str:
    """Units of a metric from its name's suffix, e.g. ``h2_g_per_100km``: ``g/(100 km)``,
    ``time_in_Cruise_s``: ``s``, ``soc_final``: ``1`` (dimensionless)."""
    return next((u for s, u in _SUFFIX_UNITS if name.endswith(s)), "1")


def now() -> str:
    return datetime.now(UTC).isoformat(timespec="seconds")


def content_digest(nc: Any) -> str:
    """SHA-256 (hex) of the content of an open ``netCDF4.Dataset``: its dimensions, every
    global attribute but :data:`CHECKSUM`, and every variable's name, dimensions, type,
    attributes and raw values (text ones included).

    Hand-written on purpose: netCDF and HDF5 offer per-chunk checksums of numeric data
    only (``fletcher32``), and the bytes of the file itself change with an attribute's
    rewrite; this reads the content as stored (no decoding, no masking), so that the
    digest of the file as written and as read are the same function of the same values.
    """
    h = hashlib.sha256()

    def put(*items: Any) -> None:
        for item in items:
            if isinstance(item, str):
                data = b"s" + item.encode("utf-8", "surrogatepass")
            else:
                a = np.asarray(item)
                if a.dtype.kind == "O":  # variable-length strings
                    parts = [str(e).encode("utf-8", "surrogatepass") for e in a.ravel()]
                    data = b"O" + str(a.shape).encode() + b"".join(
                        len(x).to_bytes(8, "little") + x for x in parts)
                else:
                    data = (a.dtype.str + str(a.shape)).encode() + \
                        np.ascontiguousarray(a).tobytes()
            h.update(len(data).to_bytes(8, "little"))
            h.update(data)

    for name in sorted(nc.dimensions):
        put("dimension", name, len(nc.dimensions[name]))
    for name in sorted(set(nc.ncattrs()) - {CHECKSUM}):
        put("attribute", name, nc.getncattr(name))
    for name in sorted(nc.variables):
        var = nc.variables[name]
        var.set_auto_maskandscale(False)
        var.set_auto_chartostring(False)
        put("variable", name, "/".join(var.dimensions), str(getattr(var.dtype, "str", var.dtype)))
        for a in sorted(var.ncattrs()):
            put("attribute", a, var.getncattr(a))
        put(var[...])
    return h.hexdigest()


class _NotArchive(Exception):
    pass


def _read(path: Path, part: bool = False) -> xr.Dataset:
    """The archive (or an older version's ``.nc`` part) at ``path``, its checksums verified."""
    import netCDF4

    try:
        with netCDF4.Dataset(path) as nc:
            names = set(nc.ncattrs())
            fmt = nc.getncattr(MARK) if MARK in names else None
            if fmt is None or "status" not in nc.variables or "key" not in nc.variables:
                raise _NotArchive
            if fmt == FORMAT:
                if CHECKSUM not in names:
                    raise ValueError(f"no {CHECKSUM} attribute")
                if nc.getncattr(CHECKSUM) != content_digest(nc):
                    raise ValueError("its content does not match its checksum")
            elif fmt != 1:
                raise ValueError(f"unknown archive format {fmt!r}")
        with xr.open_dataset(path, engine="netcdf4", cache=False) as ds:
            ds = ds.load()
    except _NotArchive:
        raise StudyError(f"{path}: not a study archive (no {MARK} attribute or status "
                         f"variable); give a file written by `fchv study run`") from None
    except Exception as exc:  # a damaged file fails anywhere in the library, in any way
        what = "delete it (its evaluations are run again)" if part else \
            "restore it, or delete it (study run --restart) to start over"
        text = f"{type(exc).__name__}: {exc}".splitlines()[0]
        raise StudyError(f"{path}: cannot be read ({text}); it is damaged (checksum or "
                         f"format error): {what}") from None
    if fmt == 1 and not part:
        warnings.warn(f"{path}: written by an earlier fchv-dae, without a content checksum "
                      f"(text variables and attributes unchecked); it gets one when `fchv "
                      f"study run` next writes it", StudyWarning, stacklevel=3)
    return ds


def _read_part(path: Path, study: Study) -> list[dict]:
    """The records of one part file, checked (JSON; ``.nc`` from an older version);
    ValueError when it is damaged or fails the schema."""
    if path.suffix == ".nc":
        recs = records_of(_read(path, part=True))
    else:
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, ValueError) as exc:
            raise ValueError(f"cannot be read ({type(exc).__name__}: {exc})") from None
        if isinstance(data, dict) and set(data) == {"record", "sha256"}:
            if not isinstance(data["record"], dict) or _digest(data["record"]) != data["sha256"]:
                raise ValueError("its content does not match its checksum")
            recs = [data["record"]]
        elif isinstance(data, dict) and "key" in data:  # an older version's, no checksum
            recs = [data]
        else:
            raise ValueError("not an evaluation record")
    return [check_record(r, study) for r in recs]


def load(path: str | Path) -> xr.Dataset:
    """Read and check a study archive (for ``study show`` / ``study plot``)."""
    path = Path(path)
    if not path.is_file():
        raise StudyError(f"{path}: no such archive; run `fchv study run` first")
    return _read(path)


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
    return xr.Dataset(data, attrs={MARK: FORMAT, "Conventions": "CF-1.10", **(attrs or {})}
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
    """Write an archive: fletcher32 on every variable, then the content checksum."""
    import netCDF4

    from fchv_dae.core.results import cf_complete

    ds = ds.copy(deep=False)
    if "title" not in ds.attrs:  # CF: what the file is (the study's own name)
        import tomllib

        try:
            name = tomllib.loads(str(ds.attrs.get("study_toml", "")))["study"]["name"]
        except (tomllib.TOMLDecodeError, KeyError, TypeError):
            name = "study"
        ds.attrs["title"] = f"fchv-dae study archive: {name}"
    ds = cf_complete(ds)  # CF history, date_created, long_name everywhere
    ds.attrs[MARK] = FORMAT
    ds.attrs.pop(CHECKSUM, None)
    enc = {v: {"fletcher32": True} for v in ds.data_vars}

    def write(tmp: str) -> None:
        ds.to_netcdf(tmp, engine="netcdf4", encoding=enc)
        with netCDF4.Dataset(tmp, "a") as nc:  # the digest of the content as stored
            nc.setncattr(CHECKSUM, content_digest(nc))

    atomic_write(path, write, fsync=fsync, on_interrupt="finish")


class _Replaced(Exception):
    """The lock file was removed (or replaced) by its holder after this process opened it."""


class Store:
    """The archive of one study run (a context manager holding the lock).

    ``study``: the :class:`~fchv_dae.study.spec.Study` (or its TOML text), against
    which every record is checked."""

    def __init__(self, path: str | Path, study: Study | str, var_attrs: dict[str, dict],
                 restart: bool = False, retry_failed: bool = False):
        self.path = Path(path)
        if not self.path.parent.is_dir():
            raise StudyError(f"--out {str(self.path)!r}: folder {str(self.path.parent)!r} "
                             f"does not exist; create it first")
        if self.path.suffix != ".nc":
            raise StudyError(f"--out {str(self.path)!r}: the archive must end in .nc")
        from fchv_dae.files import name_max

        longest = len(os.fsencode(self.path.name)) + len(".parts")
        if longest > name_max(str(self.path.parent)):
            raise StudyError(f"--out {str(self.path)!r}: the name is too long for the file "
                             f"system with the .parts folder beside it; choose a shorter one")
        if isinstance(study, str):
            study = Study.from_text(study, str(self.path))
        self.study, self.study_toml, self.var_attrs = study, study.to_toml(), var_attrs
        self.parts = Path(f"{self.path}.parts")
        self.lock_file = f"{self.path}.lock"
        self.lock = FileLock(self.lock_file, on_acquired=self._same_file, fallback_to_soft=False)
        for attempt in range(5):
            try:
                self.lock.acquire(timeout=0)
                break
            except _Replaced:  # its holder finished and removed it: lock the new one
                if attempt == 4:
                    raise StudyError(f"{self.path}: its lock {self.lock_file} keeps being "
                                     f"replaced; is another `fchv study run` starting and "
                                     f"stopping? try again") from None
            except Timeout:
                raise StudyError(f"{self.path}: another `fchv study run` is writing it (lock "
                                 f"{self.lock_file} held); wait for it to end or choose "
                                 f"another --out") from None
            except OSError as exc:
                raise StudyError(f"{self.path}: cannot lock {self.lock_file} ({exc}); put the "
                                 f"archive on a file system with file locks") from None
        try:
            self._open(restart, retry_failed)
        except BaseException:
            self._unlock()
            raise

    def _same_file(self, fd: int) -> None:
        """filelock's ``on_acquired``: the locked file is still the one at the name."""
        mine = os.fstat(fd)
        try:
            now_there = os.stat(self.lock_file)
        except FileNotFoundError:
            raise _Replaced from None
        if (mine.st_dev, mine.st_ino) != (now_there.st_dev, now_there.st_ino):
            raise _Replaced

    def _unlock(self) -> None:
        """Remove the lock file, then release the lock (see the module's docstring)."""
        try:
            os.unlink(self.lock_file)
        except FileNotFoundError:
            pass
        finally:
            self.lock.release()

    def _open(self, restart: bool, retry_failed: bool) -> None:
        prefix, suffix = temp_affixes(self.path)
        for stale in [*self.path.parent.glob(f"{glob.escape(prefix)}*{glob.escape(suffix)}"),
                      *self.parts.glob(".*.tmp*")]:
            stale.unlink(missing_ok=True)
        self.records: dict[str, dict] = {}
        self.results: dict[str, xr.DataArray] = {}
        self.attrs = {"study_toml": self.study_toml, "created": now()}
        self.dirty = False
        if restart:
            self.path.unlink(missing_ok=True)
            shutil.rmtree(self.parts, ignore_errors=True)
        if self.path.exists():
            self._read_archive()
        self._read_parts(retry_failed)
        for r in self.records.values():  # the status from the metrics and [validity]
            if r["status"] in ("ok", "invalid"):
                status, msg = self.study.judge(r["metrics"])
                if status != r["status"]:
                    r["status"], r["message"], self.dirty = status, msg, True
        if retry_failed:
            self.records = {k: r for k, r in self.records.items() if r["status"] != "failed"}
            self.dirty = True

    def _read_archive(self) -> None:
        """The records, results and attributes of the archive, checked against the study."""
        old = load(self.path)
        if old.attrs.get("study_toml") != self.study_toml:
            raise StudyError(f"{self.path}: holds a different study definition; run with "
                             f"--restart to discard it, or choose another --out")
        for p in self.var_attrs:
            if p not in old or old[p].attrs.get("design_variable") != 1 \
                    or old[p].dims != ("eval",):
                raise StudyError(f"{self.path}: has no column of the design variable "
                                 f"{p!r}; it was edited: restore it, or run with "
                                 f"--restart to start over")
        for r in records_of(old):
            try:
                r = check_record(r, self.study)
            except ValueError as exc:
                raise StudyError(f"{self.path}: the run {r.get('key')!r}: {exc}; the "
                                 f"archive was edited: restore it, or run with --restart "
                                 f"to start over") from None
            self.records[r["key"]] = r
        self.results = {k: old[k] for k in old.data_vars if "eval" not in old[k].dims}
        self.attrs = {k: v for k, v in old.attrs.items()
                      if k not in (MARK, "Conventions", CHECKSUM)}
        self.dirty = old.attrs.get(MARK) != FORMAT  # an older format: rewritten

    def _read_parts(self, retry_failed: bool) -> None:
        """The finished evaluations not yet merged (one part file each), checked; a
        damaged part is an error, or with ``retry_failed`` deleted to run again."""
        parts = [*self.parts.glob("*.json"), *self.parts.glob("*.nc")]  # (.nc: older)
        for part in sorted(p for p in parts if not p.name.startswith(".")):
            try:
                recs = _read_part(part, self.study)
            except ValueError as exc:
                if not retry_failed:
                    raise StudyError(f"{part}: {exc}; the part is damaged or was edited: "
                                     f"run with --retry-failed to run its evaluation again, "
                                     f"or delete it") from None
                warnings.warn(f"{part}: {exc}; refused and deleted, its evaluation runs "
                              f"again", StudyWarning, stacklevel=3)
                part.unlink()
                continue
            for r in recs:
                if r["key"] not in self.records:
                    self.records[r["key"]] = r
                    self.dirty = True

    def __enter__(self) -> Store:
        return self

    def __exit__(self, *exc: Any) -> None:
        try:
            self.consolidate()
        finally:
            self._unlock()

    def add(self, rec: dict) -> None:
        """Record one finished evaluation (one small file; O(1))."""
        from fchv_dae.core import interrupts

        try:
            check_record(rec, self.study)
        except ValueError as exc:  # what the reader would refuse is never written
            raise StudyError(f"the run {rec.get('key')!r} cannot be recorded: {exc}") from None
        self.parts.mkdir(exist_ok=True)
        name = hashlib.sha1(rec["key"].encode()).hexdigest()[:20]
        text = part_text(rec)
        with interrupts.deferred(hold=True):  # the part and the record in memory, or neither
            atomic_write(self.parts / f"{name}.json", lambda tmp: Path(tmp).write_text(text),
                         fsync=False, on_interrupt="finish")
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
        """Merge the finished evaluations into the archive, atomically; drop the parts.
        Ctrl-C and SIGTERM wait for the end of the merge."""
        from fchv_dae.core import interrupts

        if not self.dirty:
            return
        with interrupts.deferred(hold=True):
            self.attrs["updated"] = now()
            _write(self.dataset(), self.path, fsync=True)
            shutil.rmtree(self.parts, ignore_errors=True)
            self.dirty = False

