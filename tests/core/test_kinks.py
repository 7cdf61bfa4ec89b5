"""Runs of table-kink segments in one compiled call (CompiledModel._kink_run).

Reference: the event loop's own segment-by-segment calls. A run performs the same
operations on the same numbers (the kink's re-initialisation, the one-point
integrator call, the guards at its end), so the Datasets must be identical, not
merely close: any difference means the run took a segment the loop would have
handled otherwise (an event at a kink, a crossing inside a segment, an output time
inside it)."""

import collections

import pytest

import fchv_dae as fd
from fchv_dae.core import codegen
from fchv_dae.core.casadi_backend import KINK_RUN
from fchv_dae.simulation import VEHICLE_OPTIONS, cached_model

needs_cc = pytest.mark.skipif(codegen.compiler() is None, reason="no C compiler on the PATH")


def _runs(veh, cycle, monkeypatch, **kw):
    """The Dataset with runs and without them, and what the runs did."""
    m = cached_model(veh, VEHICLE_OPTIONS)
    fd.simulate(veh, cycle, **kw)  # (compiles the library on first use)
    assert m._kinks is not None
    seen = collections.Counter()
    run = m._kink_run

    def counted(si, *a):
        n, R, crossed = run(si, *a)
        seen["calls"] += 1
        seen["taken"] += n
        seen["full" if n == KINK_RUN else f"stop{int(R[-1, n])}"] += 1
        return n, R, crossed

    monkeypatch.setattr(m, "_kink_run", counted)
    on = fd.simulate(veh, cycle, **kw)
    monkeypatch.setattr(m, "_kinks", None)
    off = fd.simulate(veh, cycle, **kw)
    for ds in (on, off):
        for k in ("date_created", "history"):
            ds.attrs.pop(k, None)
    return on, off, seen


@needs_cc
def test_runs_give_the_loops_own_numbers_on_udds(monkeypatch):
    # UDDS: 963 input segments, 276 of its 396 events at table kinks (the accelerator
    # pedal's sign follows the driver's feed-forward, which jumps there)
    on, off, seen = _runs(fd.vehicles.paper_fchv(), "UDDS", monkeypatch)
    assert on.identical(off)
    assert on.attrs["n_events"] == 396
    # most segments taken in runs, and every way a run ends met: a full run, an event
    # at a kink (1), a crossing inside a segment (2), a segment the loop takes (3)
    assert seen["taken"] > 600
    assert all(seen[k] for k in ("full", "stop1", "stop2", "stop3")), seen


@needs_cc
@pytest.mark.parametrize("step", [2.0, 0.5])
def test_runs_with_other_output_steps(step, monkeypatch):
    # 2 s: every other segment ends between output times (taken, not recorded);
    # 0.5 s: an output time inside every 1-s segment (none taken)
    on, off, seen = _runs(fd.vehicles.paper_fchv(), "HWFET", monkeypatch, output_step=step)
    assert on.identical(off)
    if step == 2.0:
        assert seen["taken"] > 400, seen
    else:
        assert seen["calls"] == 0, seen


@needs_cc
def test_a_failed_run_leaves_the_segments_to_the_loop(monkeypatch):
    # a run whose call fails (an integrator error inside it) takes nothing; the loop's
    # own calls (with their retries) take those segments
    veh = fd.vehicles.paper_fchv()
    m = cached_model(veh, VEHICLE_OPTIONS)
    fd.simulate(veh, "HWFET")
    ref = fd.simulate(veh, "HWFET")
    kinks, calls = m._kinks, []

    def failing(*a):
        calls.append(1)
        if len(calls) % 3 == 0:
            raise RuntimeError("Error in Function::call for 'kinks': Evaluation failed")
        return kinks(*a)

    monkeypatch.setattr(m, "_kinks", failing)
    ds = fd.simulate(veh, "HWFET")
    assert len(calls) > 30
    for d in (ds, ref):
        for k in ("date_created", "history"):
            d.attrs.pop(k, None)
    assert ds.identical(ref)
