"""What the commands print: the quiet switch, a closed stdout, progress bars and
the headline rows."""

from __future__ import annotations

import os
import re
import sys


def _say_rows(attrs, rows) -> None:
    """One aligned line per quantity of ``rows`` (a presentation's headline:
    :class:`fchv_dae.vehicles.presentation.Quantity`) the attributes hold."""
    for q in rows:
        v = attrs[q.metric]
        say(f"  {q.label:<24} {q.fmt.format(int(v) if q.fmt == '{:d}' else v):>12} {q.unit}")
        if q.if_negative and v < 0:
            say(f"    ({q.if_negative})")


#: Python argument spellings in library messages -> the CLI option that does the same
_CLI_SPELLING = [
    (re.compile(r"\bpass speed_unit='m/s', 'km/h' or 'mph'"),
     "pass --speed-unit m/s, km/h or mph"),
    (re.compile(r"\bspeed_unit=('[^']*'|\S+)"), r"--speed-unit \1"),
    (re.compile(r"\bdrop speed_unit\b"), "drop --speed-unit"),
    (re.compile(r"\boutput_step = "), "--step "),
    (re.compile(r"use fchv_dae\.cycles\.from_csv\(path\)"), "pass its CSV path to --cycle"),
    # a --set quantity (the only string parameter values of a command)
    (re.compile(r"^parameter '([\w.]+)' = '([^']*)': "), r"--set \1=\2: "),
]


def for_cli(message: str) -> str:
    """A library error message with its Python argument names in CLI spelling.

    >>> for_cli("unknown speed_unit='kph'; use one of 'm/s', 'km/h', 'mph'")
    "unknown --speed-unit 'kph'; use one of 'm/s', 'km/h', 'mph'"
    """
    for pattern, repl in _CLI_SPELLING:
        message = pattern.sub(repl, message)
    return message


_QUIET = False


#: stdout's reader went away (``fchv simulate ... | head -1``): the command goes on
#: (its files are written), prints nothing more and exits with 141
_STDOUT_GONE = False


def _stdout_to_devnull() -> None:
    """Point stdout at devnull (its reader went away), so that neither a later print
    nor the interpreter's final flush can fail."""
    global _STDOUT_GONE
    _STDOUT_GONE = True
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())
    os.close(devnull)


def say(*args, **kwargs) -> None:
    """print() unless ``--quiet``; a closed stdout (BrokenPipeError) does not stop the
    command: a result is never lost for a message."""
    if not _QUIET and not _STDOUT_GONE:
        try:
            print(*args, **kwargs)
        except BrokenPipeError:
            _stdout_to_devnull()


def _progress(desc: str, unit: str = "it"):
    """A progress bar on stderr (:func:`fchv_dae.progress.progress`): none with
    ``--quiet`` or when stderr is not a terminal."""
    from ..progress import progress

    return progress(desc, enabled=not _QUIET, unit=unit)
