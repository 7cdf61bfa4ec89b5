"""C code of CasADi functions, compiled with the C compiler on the PATH.

:func:`compiled` writes a Function as C (CasADi's ``CodeGenerator``), compiles it
into a shared library with ``$CC`` or ``gcc`` (``-O2``) and loads it back
(``casadi.external``); :func:`compiled_many` does several at once, the compilers side
by side. Without a compiler, or when compiling fails, it returns
None and the caller keeps the CasADi virtual machine (same results, bit for bit
on the paper vehicle). A library compiled for a cached model is kept beside its
cache entry (:mod:`fchv_dae.core.model_cache`), so a new process loads it in
milliseconds instead of compiling again. Optimisation level, measured on the paper
vehicle's five integrators (whole runs, medians of 9 alternating in one process):
``-O1`` compiles in 6.1 s one after the other, ``-O2`` in 8.5 s with NEDC 4.5 % and
UDDS 5.5 % faster, ``-O3`` in 11.7 s with NEDC 3.4 % and UDDS 6.7 % faster (an earlier
measure of the calls alone: ``-O0`` 1.8x slower than ``-O1``). ``-O2``, compiled side
by side on two cores, costs less wall time than ``-O1`` one after the other did.
``-march=native`` is not used: a cache folder shared by machines of different CPUs
would load a library that stops the process with SIGILL.

Why not CasADi's own ``jit`` option: its shell compiler runs the compiler through
C's ``system()``, which by POSIX ignores SIGINT in the calling process while the
compiler runs, so a Ctrl-C (or a SIGINT from a supervisor) during the ~1 s compile
was lost and the run went on (tests/robust/test_interrupts.py caught it); and its
binaries outlive the process only embedded in a serialised Function (0.5 MB
each). Here the compiler is a :mod:`subprocess` child: a signal reaching this
process is recorded (:mod:`fchv_dae.core.interrupts`) and delivered as soon as
the compiler returns.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
from collections.abc import Callable
from pathlib import Path

import casadi as ca

from ..files import atomic_write
from ..log import solver_logger
from . import interrupts

#: Flags of every compile (optimisation level: see the module docstring).
FLAGS = ("-O2", "-fPIC", "-shared")


def compiler() -> str | None:
    """Path of the C compiler (``$CC``, else ``gcc``, else ``cc``), or None when there
    is none or ``FCHV_DAE_JIT=off``."""
    if os.environ.get("FCHV_DAE_JIT", "").strip().lower() in ("off", "0", "no"):
        return None
    for name in (os.environ.get("CC"), "gcc", "cc"):
        if name and (path := shutil.which(name)):
            return path
    return None


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()[:16]


def compiled(name: str, build, folder: Path | None, tag: str) -> ca.Function | None:
    """The Function ``build()`` (named ``name``) as compiled C: loaded from
    ``folder/<tag>-<sha256>.so`` when that library exists intact, else generated,
    compiled and (when ``folder`` is given) stored there atomically; None when there
    is no compiler or the compile fails."""
    return compiled_many([(name, build, tag)], folder)[0]


def compiled_many(jobs: list[tuple[str, Callable[[], ca.Function], str]],
                  folder: Path | None) -> list[ca.Function | None]:
    """:func:`compiled` for several ``(name, build, tag)`` at once: the libraries not
    in ``folder`` are compiled side by side, one compiler per usable CPU (the paper
    vehicle's five integrators at ``-O2`` on two cores: 8.5 s one after the other,
    ~5 s side by side). None for each one that cannot be compiled."""
    out: list[ca.Function | None] = [_load(name, folder, tag) for name, _, tag in jobs]
    todo = [i for i, f in enumerate(out) if f is None]
    cc = compiler() if todo else None
    if cc is None:
        return out
    try:
        with tempfile.TemporaryDirectory(prefix="fchv-dae-cc-") as tmp:
            srcs = {}
            for i in todo:
                f = jobs[i][1]()
                gen = ca.CodeGenerator(f"{f.name()}.c", {"with_header": False})
                gen.add(f)
                gen.generate(tmp + os.sep)
                srcs[i] = f.name()
            results = _run_compilers(cc, tmp, {i: (f"{srcs[i]}.c", f"{jobs[i][2]}.so")
                                              for i in todo})
            for i, err in results.items():
                if err is not None:
                    solver_logger.debug("compiling %s with %s failed (%s); the CasADi "
                                        "virtual machine runs it", srcs[i], cc, err)
                    continue
                out[i] = _keep(Path(tmp) / f"{jobs[i][2]}.so", srcs[i], folder, jobs[i][2])
    except (OSError, RuntimeError) as exc:  # no writable temporary folder, ...
        solver_logger.debug("compiling failed (%s); the CasADi virtual machine runs it", exc)
    return out


def _load(name: str, folder: Path | None, tag: str) -> ca.Function | None:
    """The library ``folder/<tag>-<sha256>.so`` when one exists intact."""
    if folder is None:
        return None
    # a library is named by its own SHA-256: one that does not match (truncated,
    # damaged) is never loaded (loading a truncated one crashes the process with
    # SIGBUS) and is deleted
    for lib in sorted(folder.glob(f"{tag}-*.so")):
        if _digest(lib) != lib.stem.rsplit("-", 1)[1]:
            solver_logger.debug("compiled library %s damaged; removed", lib)
            lib.unlink(missing_ok=True)
            continue
        try:
            return ca.external(name, str(lib))
        except RuntimeError as exc:  # e.g. built for another machine
            solver_logger.debug("compiled library %s unusable (%s); rebuilt", lib, exc)
            lib.unlink(missing_ok=True)
    return None


def _run_compilers(cc: str, cwd: str, jobs: dict) -> dict:
    """Compile ``{key: (source, library)}`` in ``cwd``, at most one compiler per usable
    CPU at a time; ``{key: None (compiled) or the compiler's first error line}``. The
    compilers are children of this process: a signal here (recorded by
    :mod:`fchv_dae.core.interrupts`) is delivered before the next compiler would start
    or when the last one returns, and compilers still running then are killed."""
    width = parallel_width()
    waiting, running, done = list(jobs), {}, {}
    try:
        while waiting or running:
            while waiting and len(running) < width:
                interrupts.check()  # a signal since the last start: start no more
                key = waiting.pop(0)
                src, lib = jobs[key]
                running[key] = subprocess.Popen([cc, *FLAGS, src, "-o", lib, "-lm"], cwd=cwd,
                                                stdout=subprocess.DEVNULL,
                                                stderr=subprocess.PIPE, text=True)
            key = next(iter(running))
            proc = running.pop(key)
            _, err = proc.communicate()
            lines = err.splitlines()
            done[key] = None if proc.returncode == 0 else next(
                (ln for ln in lines if "error" in ln), lines[-1] if lines else
                f"exit status {proc.returncode}")
    finally:
        for proc in running.values():
            proc.kill()
            proc.wait()
    interrupts.check()  # a signal during the compile stops the run here
    return done


def parallel_width() -> int:
    """Compilers run side by side: the CPUs this process may use."""
    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return max(1, os.cpu_count() or 1)


def _keep(out: Path, name: str, folder: Path | None, tag: str) -> ca.Function:
    """Load the compiled library ``out``, kept first in ``folder`` under its SHA-256."""
    if folder is not None:
        lib = folder / f"{tag}-{_digest(out)}.so"
        try:
            folder.mkdir(parents=True, exist_ok=True)
            atomic_write(lib, lambda part: shutil.copyfile(out, part))
            out = lib
        except OSError as exc:  # a cache that cannot be written (or is a file):
            solver_logger.debug("compiled library not kept (%s)", exc)  # load from tmp
    return ca.external(name, str(out))
