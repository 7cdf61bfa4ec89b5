"""C code of CasADi functions, compiled with the C compiler on the PATH.

:func:`compiled_library` writes Functions as C (CasADi's ``CodeGenerator``),
compiles them into one shared library with ``$CC`` or ``gcc`` (``-O2``) and loads
them back (``casadi.external``). Without a compiler, or when compiling fails, it gives
None for each and the caller keeps the CasADi virtual machine (same results, bit for bit
on the paper vehicle). A library compiled for a cached model is kept beside its
cache entry (:mod:`fchv_dae.core.solver.cache`), so a new process loads it in
milliseconds instead of compiling again. Optimisation level, measured on the paper
vehicle's five integrators (whole runs, medians of 9 alternating in one process;
compile times of five separate libraries one after the other): ``-O1`` 6.1 s,
``-O2`` 8.5 s with NEDC 4.5 % and UDDS 5.5 % faster, ``-O3`` 11.7 s with NEDC 3.4 %
and UDDS 6.7 % faster (an earlier measure of the calls alone: ``-O0`` 1.8x slower
than ``-O1``). The five integrators share their DAE functions: as one library at
``-O2`` they compile in 1.7-2.4 s. ``-march=native`` is not used: a cache folder shared
by machines of different CPUs would load a library that stops the process with
SIGILL.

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

from ...files import atomic_write
from ...log import solver_logger
from .. import interrupts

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


#: seconds a process waits for another that compiles the same library (then it compiles
#: on its own; choice: twice the longest compile measured, 29 s)
LOCK_WAIT = 60.0


def compiled_library(funcs: list[tuple[str, Callable[[], ca.Function]]], folder: Path | None,
                     tag: str) -> list[ca.Function | None]:
    """The Functions ``build()`` (named ``name``) as compiled C, in one library: loaded
    from ``folder/<tag>-<sha256>.so`` when that library exists intact and holds them,
    else generated, compiled and (when ``folder`` is given) stored there atomically.
    Their common parts are generated and compiled once (the paper vehicle's five
    integrators at ``-O2``: one C source of 355 kB, compiled in 1.7-2.4 s, against five
    of 125 kB in 1.5 s each). All None when it cannot be compiled."""
    if folder is None:
        return _load_or_compile(funcs, folder, tag)
    # one process compiles a library, the others that need it at the same moment (a
    # study's workers on first use) wait and load it: the paper vehicle's sensitivity
    # library took 12 s of each of two workers before
    from filelock import FileLock, Timeout

    try:
        folder.mkdir(parents=True, exist_ok=True)
        with FileLock(str(folder / f"{tag}.lock"), timeout=LOCK_WAIT):
            return _load_or_compile(funcs, folder, tag)
    except (OSError, Timeout) as exc:  # (no lock to be had: compile alone, as before)
        solver_logger.debug("no lock on %s (%s); compiled without it", tag, exc)
        return _load_or_compile(funcs, folder, tag)


def _load_or_compile(funcs, folder, tag):
    names = [n for n, _ in funcs]
    lib = _load(folder, tag)
    if lib is not None:
        try:
            return [ca.external(n, str(lib)) for n in names]
        except RuntimeError as exc:  # e.g. built for another machine, or other contents
            solver_logger.debug("compiled library %s unusable (%s); rebuilt", lib, exc)
            lib.unlink(missing_ok=True)
    cc = compiler()
    if cc is None:
        return [None] * len(funcs)
    fs = [build() for _, build in funcs]
    try:
        return _compile(fs, cc, folder, tag)
    except (OSError, RuntimeError) as exc:  # no writable temporary folder, ...
        solver_logger.debug("compiling %s failed (%s); the CasADi virtual machine runs it",
                            ", ".join(names), exc)
        return [None] * len(funcs)


def _load(folder: Path | None, tag: str) -> Path | None:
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
        return lib
    return None


def _compile(fs: list[ca.Function], cc: str, folder: Path | None, tag: str
             ) -> list[ca.Function | None]:
    with tempfile.TemporaryDirectory(prefix="fchv-dae-cc-") as tmp:
        src = f"{fs[0].name()}.c"
        gen = ca.CodeGenerator(src, {"with_header": False})
        for f in fs:
            gen.add(f)
        gen.generate(tmp + os.sep)
        out = Path(tmp) / f"{tag}.so"
        run = subprocess.run([cc, *FLAGS, src, "-o", out.name, "-lm"], cwd=tmp,
                             capture_output=True, text=True, check=False)
        interrupts.check()  # a signal during the compile stops the run here
        if run.returncode != 0:
            lines = run.stderr.splitlines()  # the compiler's first error line
            err = next((ln for ln in lines if "error" in ln), lines[-1] if lines else "")
            solver_logger.debug("compiling %s with %s failed (%s); the CasADi virtual "
                                "machine runs it", src, cc, err)
            return [None] * len(fs)
        if folder is not None:
            lib = folder / f"{tag}-{_digest(out)}.so"
            try:
                folder.mkdir(parents=True, exist_ok=True)
                atomic_write(lib, lambda part: shutil.copyfile(out, part))
                out = lib
            except OSError as exc:  # a cache that cannot be written (or is a file):
                solver_logger.debug("compiled library not kept (%s)", exc)  # load from tmp
        return [ca.external(f.name(), str(out)) for f in fs]
