"""Disk cache of compiled models: a new process skips flattening and compilation.

Building the paper vehicle's solver takes ~1 s in every new process (sympy's
simplification while the components' equations are built and flattened, ~75 %;
causalisation and the CasADi functions, the rest), which every study worker
paid again. :func:`compile_model` looks here first.

Key: a SHA-256 over everything the compiled model is a function of, computed
without flattening (which is the cost to save):

* the pickled component tree (instance values, tables, bindings, connections,
  names; the compiled-model cache held on a system left out);
* the source of every module defining a class in the tree (and its bases) and of
  the whole fchv_dae package (equations, flattening, causalisation, backend); for a
  class defined where there is no module file (a notebook cell, ``python -c``,
  ``exec``, ``python - < script.py`` whose ``__file__`` is ``'<stdin>'``) its own
  source where :func:`inspect.getsource` finds it (Python >=
  3.13 for notebook cells), else the model is not cached: an edited class is
  never served its old model;
* the solver options and the versions of Python, sympy, CasADi and numpy.

A model whose tree cannot be pickled is simply not cached. Equations that
read anything else (globals of another module, files) are not covered by the key:
set ``FCHV_DAE_CACHE=off`` for such a model. Entries are pickles
(CasADi functions serialised with ``casadi.global_pickle_context``, the
integrator and Newton plugins rebuilt on load) written atomically; an entry that cannot be
read is ignored and rewritten. The folder is ``$FCHV_DAE_CACHE`` if set (``off``
or an empty value disables the cache), else ``$XDG_CACHE_HOME/fchv_dae``
(``~/.cache/fchv_dae``); it keeps the :data:`KEEP` (``$FCHV_DAE_CACHE_KEEP``) most
recently used entries
(~0.7 MB each for the paper vehicle) with their compiled integrators
(``<key>-dae<k>-<sha256>.so``, ~0.1 MB each: :mod:`fchv_dae.core.solver.codegen`). Delete the folder
to clear it.
"""

from __future__ import annotations

import contextlib
import hashlib
import inspect
import io
import os
import pickle
import sys
from pathlib import Path

import casadi as ca

from ...files import atomic_write
from ..cache_folder import cache_dir
from .model import CompiledModel

__all__ = ["FORMAT", "KEEP", "cache_dir", "load", "model_key", "store"]

#: Bumped when the layout of a cache entry changes.
FORMAT = 3
#: Entries kept in the folder (older ones are removed when a new one is written).
KEEP = 32

_PACKAGE = Path(__file__).resolve().parents[2]
_package_digest: str | None = None


def _package_sources() -> str:
    global _package_digest
    if _package_digest is None:
        h = hashlib.sha256()
        for f in sorted(_PACKAGE.rglob("*.py")):
            h.update(str(f.relative_to(_PACKAGE)).encode())
            h.update(f.read_bytes())
        _package_digest = h.hexdigest()
    return _package_digest


class _TreePickler(pickle.Pickler):
    """Pickles a component tree, leaving out compiled models cached on it."""

    def persistent_id(self, obj):
        if isinstance(obj, CompiledModel):
            return "compiled-model"
        return None


def model_key(system, options) -> str | None:
    """The cache key of ``system`` (a component tree or a FlatSystem) compiled with
    ``options``, or None when it cannot be computed (unpicklable tree)."""
    buf = io.BytesIO()
    state = getattr(system, "__dict__", {})
    try:
        saved = state.pop("_compiled_models", None)
        try:
            _TreePickler(buf, protocol=4).dump(system)
        finally:
            if saved is not None:
                state["_compiled_models"] = saved
    except Exception:  # noqa: BLE001 - not picklable: not cacheable
        return None
    import numpy
    import sympy

    h = hashlib.sha256()
    for part in (f"format {FORMAT}", sys.version, sympy.__version__, ca.__version__,
                 numpy.__version__, options.to_json(), _package_sources()):
        h.update(part.encode())
        h.update(b"\0")
    files, sources = set(), set()
    for comp in getattr(system, "walk", lambda: [system])():
        for cls in type(comp).__mro__:
            if cls.__module__ == "builtins":
                continue
            f = getattr(sys.modules.get(cls.__module__), "__file__", None)
            if f and Path(f).is_file():
                files.add(f)
                continue
            # no file (a notebook cell, ``python -c``, exec, or a ``__file__`` that is
            # none: ``python - < script.py`` sets '<stdin>'): the class's own source
            try:
                sources.add(inspect.getsource(cls))
            except (OSError, TypeError):
                return None  # nothing to tell an edited class from the old one: not cached
    for f in sorted(files):
        h.update(f.encode())
        try:
            h.update(Path(f).read_bytes())
        except OSError:  # removed or unreadable since: nothing to key on, not cached
            return None
    for text in sorted(sources):
        h.update(text.encode())
    h.update(buf.getvalue())
    return h.hexdigest()


def load(key: str):
    """The compiled model stored under ``key``, or None."""
    folder = cache_dir()
    if folder is None:
        return None
    path = folder / f"{key}.pkl"
    try:
        data = path.read_bytes()
        with ca.global_unpickle_context():
            model = pickle.loads(data)
    except Exception:  # noqa: BLE001 - missing, partial or stale entry: compile again
        return None
    if not isinstance(model, CompiledModel):
        return None
    with contextlib.suppress(OSError):  # used now: the last to be removed (see store)
        os.utime(path)
    return model


def keep() -> int:
    """Entries the folder keeps: ``$FCHV_DAE_CACHE_KEEP`` if set (a whole number >= 1),
    else :data:`KEEP`."""
    text = os.environ.get("FCHV_DAE_CACHE_KEEP", "").strip()
    try:
        return max(1, int(text)) if text else KEEP
    except ValueError:
        return KEEP


def store(key: str, model) -> None:
    """Store ``model`` under ``key`` (atomically; silently skipped when the folder
    cannot be written or the model cannot be pickled)."""
    folder = cache_dir()
    if folder is None:
        return
    try:
        with ca.global_pickle_context():
            data = pickle.dumps(model, protocol=4)
        folder.mkdir(parents=True, exist_ok=True)
        atomic_write(folder / f"{key}.pkl", lambda tmp: Path(tmp).write_bytes(data))
        # the least recently used go first (load touches an entry): a model every run
        # loads stayed the oldest written and was the first removed
        entries = sorted(folder.glob("*.pkl"), key=lambda f: f.stat().st_mtime)
        for old in entries[:-keep()]:
            old.unlink(missing_ok=True)
            for lib in [*folder.glob(f"{old.stem}-*.so"), *folder.glob(f"{old.stem}-*.lock")]:
                lib.unlink(missing_ok=True)  # its compiled functions and their locks
    except Exception:  # noqa: BLE001 - a cache is an optimisation, never an error
        return
