"""Command-line interface: ``fchv simulate | optimal | plot | export | cycles |
controllers | params | inspect | study``.

Every user error ends in one line on stderr (``error: <Type>: <message>``) and
exit status 2; a warning is one line ``warning: <Type>: <message>``. Ctrl-C
(SIGINT) and SIGTERM stop a command with one line and exit status 130 and 143
(128 + the signal number), without a traceback; a stopped ``simulate`` writes
no file (no ``--out``, no ``--plot`` and no ``.partial.nc``, which is kept only
for a run the solver could not finish: a stopped run is a user's decision,
not a result to inspect), nor does a stopped ``optimal``. A signal that arrives
while a file is written waits for the write's end (:func:`fchv_dae.files.atomic_write`);
one that is ignored when the command starts stays ignored.

``-q``/``--quiet`` prints errors only; ``-v`` shows the ``fchv_dae`` log (INFO),
``-vv`` also the solver's own messages (DEBUG, logger ``fchv_dae.solver``) and,
for ``study run --scheduler``, Dask's.

The package: :mod:`.parser`, :mod:`.inputs`, :mod:`.output`, :mod:`.run`
(simulate, optimal), :mod:`.commands` (the others), :mod:`.signals`.
"""

from __future__ import annotations

import logging
import signal
import sys
import warnings

from ..errors import FchvError
from . import output
from .inputs import cycle_path
from .output import _stdout_to_devnull, for_cli, say
from .parser import build_parser
from .signals import (
    _clear_caught_interrupt,
    _interrupt_in,
    _one_line_warning,
    _stopped,
    _terminate,
    startup_interrupted,
)

__all__ = ["build_parser", "cycle_path", "for_cli", "main", "run", "say",
           "startup_interrupted"]


def _configure_logging(quiet: bool, verbose: int):
    """A stderr handler on the ``fchv_dae`` logger for this command (removed after)."""
    level = (logging.ERROR if quiet else logging.WARNING if not verbose
             else logging.INFO if verbose == 1 else logging.DEBUG)
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("%(name)s: %(message)s"))
    log = logging.getLogger("fchv_dae")
    log.addHandler(handler)
    old_level = log.level
    log.setLevel(level)
    return log, handler, old_level


def main(argv=None) -> int:
    from ..errors import StudyInterrupted

    args = build_parser().parse_args(argv)
    output._QUIET = bool(args.quiet)
    log, handler, old_level = _configure_logging(args.quiet, args.verbose or 0)
    old_term = None
    if hasattr(signal, "SIGTERM") and signal.getsignal(signal.SIGTERM) is signal.SIG_DFL:
        try:
            old_term = signal.signal(signal.SIGTERM, _terminate)
        except ValueError:  # not the main thread
            pass
    try:
        with warnings.catch_warnings():
            warnings.showwarning = _one_line_warning
            code = args.func(args)
        if not output._STDOUT_GONE:
            sys.stdout.flush()  # (a closed pipe: BrokenPipeError, below)
        return 141 if output._STDOUT_GONE else code
    except StudyInterrupted as exc:
        print(str(exc), file=sys.stderr)
        return exc.code
    except FchvError as exc:
        print(f"error: {type(exc).__name__}: {for_cli(str(exc))}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        # the reader went away (``fchv params | head``): stop quietly, as cat does;
        # stdout is pointed at devnull so the interpreter's final flush cannot fail
        _stdout_to_devnull()
        return 141  # 128 + SIGPIPE, the shell's code for a process killed by it
    except KeyboardInterrupt as exc:
        return _stopped(exc)
    except Exception as exc:
        stop = _interrupt_in(exc)
        if stop is None:
            raise  # a bug: its traceback is wanted
        return _stopped(stop)
    finally:
        output._STDOUT_GONE = False
        if old_term is not None:
            signal.signal(signal.SIGTERM, old_term)
        log.removeHandler(handler)
        log.setLevel(old_level)
        output._QUIET = False


def run() -> None:
    """The ``fchv`` command: :func:`main`, then exit with its code. Before the
    interpreter shuts down, the objects left are frozen out of the cyclic garbage
    collector (:func:`gc.freeze`): its final passes over the sympy, xarray and CasADi
    objects of a run took 0.3 s of every command that simulates (fresh process that
    imports the simulation stack: exit 0.30 -> 0.04 s). Results are written and
    closed before this point; what is still referenced is left to the operating
    system, as at any exit. From then on SIGINT and SIGTERM are ignored: the
    command has its exit code, and a signal repeated now (Ctrl-C pressed three
    times, the first one stopped the command) ended the interpreter by the signal
    instead (killed by SIGINT, or a traceback)."""
    try:
        code = main()
    except SystemExit as exc:  # (--help, a usage error; a Ctrl-C while the package
        code = exc.code  # imports a submodule: fchv_dae.__getattr__ exits with 130)
    except BaseException:  # a bug's traceback, exit code 1 (a Ctrl-C that escapes
        _clear_caught_interrupt()  # here sets the flag again, rightly)
        raise
    for s in (signal.SIGINT, getattr(signal, "SIGTERM", None)):
        if s is not None:
            signal.signal(s, signal.SIG_IGN)
    import gc

    gc.freeze()
    _clear_caught_interrupt()
    sys.exit(code)
