"""A record of one run's discrete decisions, for the sensitivity pass
(:mod:`.sensitivity`): which events fired at which time, and which of those times were
located crossings (their time depends on the parameters) rather than time events (a
table kink, the start). Off unless a :func:`tracing` block is active in the thread:
the event loop then pays one attribute look-up per event round."""

from __future__ import annotations

import contextlib
import threading
from types import SimpleNamespace

_LOCAL = threading.local()


@contextlib.contextmanager
def tracing():
    """``with tracing() as tr:`` a run in the block leaves in ``tr.rounds`` its event
    rounds in order, ``("located", t, [events])`` before the rounds of a located
    crossing and ``("round", t, [events])`` for each round fired at ``t``, and in
    ``tr.run`` what its Dataset was built from (:func:`capture`)."""
    before = getattr(_LOCAL, "trace", None)
    tr = _LOCAL.trace = SimpleNamespace(rounds=[], run=None)
    try:
        yield tr
    finally:
        _LOCAL.trace = before


def active():
    """The active trace of this thread, or None."""
    return getattr(_LOCAL, "trace", None)


def note(kind: str, t: float, events) -> None:
    tr = getattr(_LOCAL, "trace", None)
    if tr is not None:
        tr.rounds.append((kind, float(t), [int(k) for k in events]))


def capture(**run) -> None:
    """The run's output times, records, parameter vector, event log and input segments
    (what :func:`~fchv_dae.core.results.make_dataset` and the replay need)."""
    tr = getattr(_LOCAL, "trace", None)
    if tr is not None:
        tr.run = SimpleNamespace(**run)
