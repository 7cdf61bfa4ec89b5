"""Integrator choice (SolverOptions.method) and C code of the integrators (core/codegen.py)."""

import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import fchv_dae as fd
from fchv_dae.core import SolverOptions, compile_model
from fchv_dae.core.solver import codegen
from fchv_dae.core.solver.options import METHODS
from fchv_dae.errors import ParameterError

from .conftest import hysteresis_circuit, needs_cc

REPO = Path(__file__).resolve().parents[2]



def _hyst_event_times(t_end=1.0):
    """The hysteresis RC's switching times from the exponential charge/discharge laws
    (as in test_simulation.test_hysteresis_event_times)."""
    ton, toff = 0.08, 0.4
    t1 = ton * np.log(8 / 2)
    t2 = t1 + toff * np.log(6 / 4)
    t3 = t2 + ton * np.log(4 / 2)
    out = [t1, t2]
    while out[-1] < t_end:
        out.append(out[-1] + (t3 - t2 if len(out) % 2 == 0 else t2 - t1))
    return [e for e in out if e < t_end]


@pytest.mark.parametrize("method", METHODS)
def test_each_method_locates_the_analytic_event_times(method):
    # both integrators at the core's default tolerances: event times to 1e-8 s
    # (located to event_tol = 1e-9 s on a solution accurate to ~1e-10 relative)
    m = compile_model(hysteresis_circuit(), SolverOptions(method=method))
    ds = m.simulate(np.linspace(0, 1, 101))
    np.testing.assert_allclose(ds["event_time"].values, _hyst_event_times(), atol=1e-8,
                               rtol=0)
    assert m.options.method in ds.attrs["solver"]


def test_unknown_method_is_a_typed_error():
    with pytest.raises(ParameterError, match=r"SolverOptions.method = 'euler'.*rosenbrock"):
        SolverOptions(method="euler")


def test_paper_vehicle_same_answer_under_both_methods():
    # issue #13's "same answers": hydrogen within 1e-4 relative of the IDAS answer (at
    # reltol 1e-6), the default method's energy balance closed below 1e-6.
    # IDAS's closes to 3.4e-6 here (UDDS 7e-5) since the vehicle's states declare
    # nominal values: its BDF steps grow where the driver's integral state had an
    # absolute tolerance of 1e-8 N (before: 2.2e-7 here, 1.0e-6 on UDDS)
    import dataclasses

    from fchv_dae.simulation import VEHICLE_OPTIONS

    veh = fd.vehicles.paper_fchv()
    cyc = fd.cycles.get("ECE15")
    ros = fd.simulate(veh, cyc).attrs
    # (IDAS at reltol 1e-6: the vehicle's 3e-6 is the Rosenbrock method's choice, at which
    # IDAS closes the balance to only 1.0e-5 here)
    idas = fd.simulate(veh, cyc, options=dataclasses.replace(VEHICLE_OPTIONS, method="idas",
                                                              jit=False, reltol=1e-6)).attrs
    assert ros["h2_consumed_g"] == pytest.approx(idas["h2_consumed_g"], rel=1e-4)
    assert ros["soc_final"] == pytest.approx(idas["soc_final"], abs=1e-5)
    assert ros["n_events"] == idas["n_events"]
    assert ros["energy_balance_error"] < 1e-6 and idas["energy_balance_error"] < 1e-5


# (WLTC 3a: IDAS on a second cycle; UDDS in the default run)
@pytest.mark.parametrize("cycle", ["UDDS", pytest.param("WLTC3a", marks=pytest.mark.slow)])
def test_paper_vehicle_runs_under_idas(cycle):
    # IDAS started from implicit unknowns more converged than its own (a battery current
    # of 1e-157 A where the rootfinders leave ~1e-12, or re-solved output points handed
    # back to it) failed with IDA_REP_RES_ERR: WLTC 3a at 771 s, UDDS at 471 s. The
    # same hydrogen as the default method's within IDAS's accuracy here (1e-5: its
    # energy balance closes to 4e-5 on these cycles) and the same events
    import dataclasses

    from fchv_dae.simulation import VEHICLE_OPTIONS

    veh = fd.vehicles.paper_fchv()
    # (IDAS at reltol 1e-6, as in the test above: at the vehicle's 3e-6 it is 2.2e-5 off)
    idas = fd.simulate(veh, cycle, options=dataclasses.replace(VEHICLE_OPTIONS, method="idas",
                                                                jit=False, reltol=1e-6)).attrs
    ros = fd.simulate(veh, cycle).attrs
    assert idas["h2_consumed_g"] == pytest.approx(ros["h2_consumed_g"], rel=1e-5)
    assert idas["n_events"] == ros["n_events"]


@needs_cc
def test_compiled_integrator_gives_the_virtual_machines_numbers(tmp_path, monkeypatch):
    monkeypatch.setenv("FCHV_DAE_CACHE", str(tmp_path))
    t = np.linspace(0, 1, 101)
    vm = compile_model(hysteresis_circuit(), SolverOptions(jit=False))
    cc = compile_model(hysteresis_circuit(), SolverOptions(jit=True))
    a, b = vm.simulate(t), cc.simulate(t)
    assert cc._integrator(1).f.class_name() == "External"  # really compiled C
    # ... and the runs went through the compiled steppers (integrator and guards in one
    # call); on the virtual machine the integrator and the guards one after the other
    assert {F.f.class_name() for F in cc._steppers.values()} == {"External"}
    assert vm._integrator(1).f.class_name() == "Rosenbrock" and not vm._steppers
    # the same arithmetic: the same numbers to the last bit, the outputs (algebraic
    # variables, aliases) too, which the library computes as well
    from fchv_dae.core.results import OUTPUT_CHUNK

    assert cc._out_maps[OUTPUT_CHUNK].f.class_name() == "External"
    assert vm._out_maps[OUTPUT_CHUNK].f.class_name() != "External"
    assert len(a.data_vars) > 10
    for name in a.data_vars:
        np.testing.assert_array_equal(a[name].values, b[name].values, err_msg=name)
    # one library beside the cache entry, under its key, holds every size of the run
    (entry,) = [f for f in tmp_path.glob("*.pkl") if f.stem == cc._cache_key]
    (lib,) = tmp_path.glob(f"{entry.stem}-dae*.so")
    assert lib.name.startswith(f"{entry.stem}-dae1-2-4-8-16-")
    assert {n for n, F in cc._integrators.items() if F.f.class_name() == "External"} == {
        1, 2, 4, 8, 16}


@needs_cc
@pytest.mark.parametrize("damage", ["garbage",
                                    # (a second kind of damage, the same rebuild)
                                    pytest.param("truncated", marks=pytest.mark.slow)])
def test_a_damaged_library_is_rebuilt_not_loaded(tmp_path, damage):
    # loading a truncated shared library crashes the process (SIGBUS): the run is in a
    # child process, and the library's name carries its checksum
    env = dict(os.environ, FCHV_DAE_CACHE=str(tmp_path), PYTHONPATH=str(REPO))
    code = ("import numpy as np; from fchv_dae.core import SolverOptions, compile_model; "
            "from tests.core.conftest import hysteresis_circuit; "
            "m = compile_model(hysteresis_circuit(), SolverOptions(jit=True)); "
            "print(m.simulate(np.linspace(0, 1, 101)).attrs['n_events'], "
            "m._integrator(1).f.class_name())")

    def run():
        return subprocess.run([sys.executable, "-c", code], env=env, cwd=REPO,
                              capture_output=True, text=True, timeout=300)

    first = run()
    assert first.returncode == 0 and first.stdout.split() == ["9", "External"], first.stderr
    for lib in tmp_path.glob("*-dae*.so"):
        data = lib.read_bytes()
        lib.write_bytes(b"garbage" if damage == "garbage" else data[:5000])
    again = run()
    assert again.returncode == 0, again.stderr  # (-7 = SIGBUS before the checksum)
    assert again.stdout.split() == ["9", "External"]
    assert len(list(tmp_path.glob("*-dae1-*.so"))) == 1  # the damaged one replaced


@needs_cc
def test_a_new_process_loads_the_libraries_instead_of_compiling(tmp_path, monkeypatch):
    monkeypatch.setenv("FCHV_DAE_CACHE", str(tmp_path))
    t = np.linspace(0, 1, 101)
    ref = compile_model(hysteresis_circuit(), SolverOptions(jit=True)).simulate(t)

    def no_compile(*a, **k):
        raise AssertionError("the compiler ran although the library was cached")

    monkeypatch.setattr(codegen.subprocess, "run", no_compile)
    m = compile_model(hysteresis_circuit(), SolverOptions(jit=True))  # from the cache
    assert m._integrator(1).f.class_name() == "External"
    np.testing.assert_array_equal(m.simulate(t)["c.v"].values, ref["c.v"].values)


@pytest.mark.parametrize("how", ["off", "no-compiler", "compiler-fails"])
def test_without_a_working_compiler_the_virtual_machine_runs(tmp_path, monkeypatch, how):
    monkeypatch.setenv("FCHV_DAE_CACHE", str(tmp_path))
    if how == "off":
        monkeypatch.setenv("FCHV_DAE_JIT", "off")
    elif how == "no-compiler":
        monkeypatch.setenv("CC", "no-such-cc")
        monkeypatch.setenv("PATH", str(tmp_path))  # neither gcc nor cc found
    else:
        monkeypatch.setenv("CC", "false")  # found, exits 1: a broken toolchain
    m = compile_model(hysteresis_circuit(), SolverOptions(jit=True))
    ds = m.simulate(np.linspace(0, 1, 101))
    assert m._integrator(1).f.class_name() == "Rosenbrock"
    assert list(tmp_path.glob("*.so")) == []
    np.testing.assert_allclose(ds["event_time"].values, _hyst_event_times(), atol=1e-8)


@needs_cc
def test_a_signal_during_the_compile_stops_the_run(tmp_path, monkeypatch):
    """SIGINT while the compiler runs is delivered when it returns (CasADi's own jit
    compiled through system(), which ignores SIGINT in the caller: the run went on)."""
    monkeypatch.setenv("FCHV_DAE_CACHE", str(tmp_path))
    real = subprocess.run
    calls = []

    def run(*a, **k):
        calls.append(a)
        os.kill(os.getpid(), signal.SIGINT)
        return real(*a, **k)

    monkeypatch.setattr(codegen.subprocess, "run", run)
    m = compile_model(hysteresis_circuit(), SolverOptions(jit=True))
    with pytest.raises(KeyboardInterrupt):
        m.simulate(np.linspace(0, 1, 101))
    assert len(calls) == 1  # stopped after the compile, nothing compiled after it


def test_a_cached_unit_string_spares_pint_in_a_new_process(tmp_path):
    # the first process reads the units with pint and remembers them; the second
    # builds the same vehicle without importing pint
    env = dict(os.environ, FCHV_DAE_CACHE=str(tmp_path))
    code = ("import sys, fchv_dae as fd; fd.vehicles.paper_fchv(); "
            "print('pint' in sys.modules)")
    first, second = (subprocess.run([sys.executable, "-c", code], env=env, check=True,
                                    capture_output=True, text=True).stdout.strip()
                     for _ in range(2))
    assert (first, second) == ("True", "False")
    assert list(tmp_path.glob("units-*.txt"))


@needs_cc
def test_a_cache_path_that_is_a_file_still_compiles(tmp_path, monkeypatch):
    # FCHV_DAE_CACHE naming a file: nothing can be kept, the run is compiled all the same
    blocker = tmp_path / "cache"
    blocker.write_text("not a folder")
    monkeypatch.setenv("FCHV_DAE_CACHE", str(blocker))
    m = compile_model(hysteresis_circuit(), SolverOptions(jit=True))
    ds = m.simulate(np.linspace(0, 1, 101))
    assert m._integrator(1).f.class_name() == "External"
    assert blocker.read_text() == "not a folder"
    np.testing.assert_allclose(ds["event_time"].values, _hyst_event_times(), atol=1e-8)


@needs_cc
def test_the_library_holds_the_sizes_the_chunk_allows(tmp_path, monkeypatch):
    # chunk = 4: grid calls of 4 and 2 points, never 8 or 16, so those are not compiled
    monkeypatch.setenv("FCHV_DAE_CACHE", str(tmp_path))
    m = compile_model(hysteresis_circuit(), SolverOptions(jit=True, chunk=4))
    m.simulate(np.linspace(0, 1, 101))
    (lib,) = tmp_path.glob(f"{m._cache_key}-dae*.so")
    assert lib.name.startswith(f"{m._cache_key}-dae1-2-4-")
    assert set(m._integrators) <= {1, 2, 4}


def test_a_failed_compile_is_not_repeated_for_each_size(tmp_path, monkeypatch):
    # the library of every size failed once: each size runs on the virtual machine,
    # without the generation and the compile being tried again at its first use
    monkeypatch.setenv("FCHV_DAE_CACHE", str(tmp_path))
    monkeypatch.setattr(codegen, "compiler", lambda: "cc")
    calls = []

    def failing(*a, **k):
        calls.append(a)
        return subprocess.CompletedProcess(a, 1, "", "error: no compiler here")

    monkeypatch.setattr(codegen.subprocess, "run", failing)
    m = compile_model(hysteresis_circuit(), SolverOptions(jit=True))
    ds = m.simulate(np.linspace(0, 1, 101))
    assert len(calls) == 1
    assert {F.f.class_name() for F in m._integrators.values()} == {"Rosenbrock"}
    assert len(m._integrators) > 1  # (grid calls of several sizes ran)
    np.testing.assert_allclose(ds["event_time"].values, _hyst_event_times(), atol=1e-8)
