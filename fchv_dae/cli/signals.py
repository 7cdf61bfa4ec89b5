"""Ctrl-C, SIGTERM and warnings on the command line: one line each, the exit code
128 + the signal."""

from __future__ import annotations

import os
import signal
import sys

from ..errors import Interrupted


def _one_line_warning(message, category, filename, lineno, file=None, line=None):
    print(f"warning: {category.__name__}: {message}", file=sys.stderr)


def _terminate(signum, frame):
    raise Interrupted(signum, "terminated (SIGTERM)")


def _interrupt_in(exc):
    """The KeyboardInterrupt behind ``exc``, if a library turned one into another
    exception (CasADi: a RuntimeError naming it; a SystemError with it set)."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        seen.add(id(exc))
        if isinstance(exc, KeyboardInterrupt):
            return exc
        if "KeyboardInterrupt" in str(exc):
            return KeyboardInterrupt(str(exc))
        exc = exc.__cause__ or exc.__context__
    return None


def startup_interrupted(exc) -> int | None:
    """The exit code (130 for Ctrl-C, 143 for SIGTERM; the one line printed) when
    ``exc``, raised while the package is imported, is an interrupt and the program is
    this CLI (``fchv`` or ``python -m fchv_dae.cli``), else None: the imports take
    seconds, before :func:`main` can handle it."""
    argv = list(getattr(sys, "orig_argv", sys.argv))
    cli = os.path.basename(sys.argv[0] if sys.argv else "") == "fchv" or \
        any(argv[k:k + 2] == ["-m", "fchv_dae.cli"] for k in range(len(argv)))
    stop = _interrupt_in(exc) if cli else None
    return None if stop is None else _stopped(stop)


def _stopped(exc) -> int:
    signum = getattr(exc, "signum", signal.SIGINT)
    name = "SIGTERM" if signum == getattr(signal, "SIGTERM", None) else "Ctrl-C"
    print(f"interrupted ({name}): stopped", file=sys.stderr)
    return 128 + int(signum)


def _clear_caught_interrupt() -> None:
    """CPython (3.10-3.13 checked) ends a `python -m fchv_dae.cli` process with SIGINT
    (its parent sees "killed by SIGINT", not the exit code) once a KeyboardInterrupt has
    escaped an exec() of a string anywhere, even one the program then caught: a Ctrl-C
    landing in the generated code of a dataclass or namedtuple while a library is
    imported (reported with one line, exit code 130; 3 of ~10 full test runs). A
    completed exec() of a string clears that flag (pythonrun.c, run_eval_code_obj)."""
    exec("pass")  # noqa: S102
