"""Ctrl-C and SIGTERM stop a simulation: never taken for a failed step, never a
changed result, one line, exit 130/143, no file."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import fchv_dae as fd
from fchv_dae.core import compile_model, interrupts
from tests.core.test_retry import power_circuit

REPO = Path(__file__).resolve().parents[2]


def _fold_circuit():
    return power_circuit()


INTERRUPT_TEXT = ("Error in Function::call for 'dae' [IdasInterface]: res failed: "
                  "KeyboardInterrupt; IDASolve returned \"IDA_RES_FAIL\"")


@pytest.mark.parametrize("grid", [False, True])
def test_retry_path_reraises_an_interrupt(monkeypatch, grid):
    """A solver failure that an interrupt caused is not retried at half step
    (or one output step at a time): the run stops with KeyboardInterrupt."""
    m = compile_model(_fold_circuit())
    name = "_integrate_grid" if grid else "_integrate"
    real = getattr(m, name)
    calls = []

    def interrupted_once(*args, **kwargs):
        calls.append(args)
        if len(calls) == 1:
            raise RuntimeError(INTERRUPT_TEXT)
        return real(*args, **kwargs)

    monkeypatch.setattr(m, name, interrupted_once)
    t = np.linspace(0.0, 1.0, 11) if grid else np.array([0.0, 1.0])
    with pytest.raises(KeyboardInterrupt):
        m.simulate(t)
    assert len(calls) == 1  # no retry


def test_signal_during_a_solver_call_is_delivered_after_it(monkeypatch):
    """SIGINT while the integrator runs: the call finishes undisturbed, then the run stops."""
    from tests.core.conftest import hysteresis_circuit

    m = compile_model(hysteresis_circuit())
    t = np.array([0.0, 0.5])
    expected = m.simulate(t)
    real = m._integrator
    seen = []

    def with_signal(k):
        integrate = real(k)

        def call(*args):
            if not seen:
                os.kill(os.getpid(), signal.SIGINT)  # arrives "inside" the solver call
            out = integrate(*args)
            seen.append(interrupts.pending())
            return out

        return call

    monkeypatch.setattr(m, "_integrator", with_signal)
    with pytest.raises(KeyboardInterrupt):
        m.simulate(t)
    assert seen == [True]  # deferred over the call, delivered right after it
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # restored
    again = m.simulate(t)  # the model is still usable, the numbers unchanged
    assert again["c.v"].values.tolist() == expected["c.v"].values.tolist()


def test_failure_with_pending_signal_is_an_interrupt():
    with interrupts.deferred():
        os.kill(os.getpid(), signal.SIGINT)
        with pytest.raises(KeyboardInterrupt):
            interrupts.check_failure(RuntimeError('IDASolve returned "IDA_LSETUP_FAIL"'))


def _long_cycle(tmp_path):
    c = fd.cycles.get("WLTC3b")
    # long enough that every signal below arrives mid-run on a fast machine
    # (~0.3 ms per simulated second at best: 54,000 s take > 15 s)
    reps = 30
    t = np.concatenate([c.time[:-1] + k * c.time[-1] for k in range(reps)] + [[reps * c.time[-1]]])
    v = np.concatenate([c.speed[:-1]] * reps + [[c.speed[-1]]])
    path = tmp_path / "long.csv"
    np.savetxt(path, np.c_[t, v], delimiter=",", header="time_s,speed_mps", comments="",
               fmt="%.6g")
    return path


def _run_and_signal(tmp_path, cycle, sig, delay):
    out = tmp_path / f"run_{sig}_{delay}.nc"
    env = dict(os.environ, PYTHONPATH=str(REPO), PYTHONUNBUFFERED="1")
    proc = subprocess.Popen([sys.executable, "-m", "fchv_dae.cli", "simulate", "--cycle",
                             str(cycle), "--out", str(out)], cwd=tmp_path, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    if delay is None:
        # while the package is imported (it takes seconds; Python's own start, the
        # first ~50 ms, is left alone)
        time.sleep(0.5)
        first = ""
    else:
        # the first line is printed when the simulation starts (after imports)
        first = proc.stdout.readline()
        assert "long" in first, first
        time.sleep(delay)
    proc.send_signal(sig)
    rest, err = proc.communicate(timeout=120)
    return proc.returncode, first + rest, err, out


@pytest.mark.parametrize("sig, delay", [(signal.SIGINT, None), (signal.SIGINT, 0.0),
                                        (signal.SIGINT, 0.7),
                                        # (the later moments, a run further on:
                                        # the same stop as at 0.7 s)
                                        pytest.param(signal.SIGINT, 2.0,
                                                     marks=pytest.mark.slow),
                                        pytest.param(signal.SIGINT, 4.0,
                                                     marks=pytest.mark.slow),
                                        (signal.SIGTERM, 1.5)])
def test_cli_stops_on_signal(tmp_path, sig, delay):
    cycle = _long_cycle(tmp_path)
    rc, out, err, path = _run_and_signal(tmp_path, cycle, sig, delay)
    lines = [ln for ln in err.splitlines() if "linesearch" not in ln]  # IDACalcIC's notes
    assert rc == 128 + sig, (rc, out, err)
    assert lines == [f"interrupted ({'Ctrl-C' if sig == signal.SIGINT else 'SIGTERM'}): "
                     "stopped"], err
    assert "Traceback" not in err and "hydrogen consumed" not in out
    assert list(tmp_path.glob("*.nc")) == [] and not path.exists()


@pytest.mark.parametrize("how, code", [("return 130", 130), ("raise SystemExit(130)", 130),
                                       ("raise ZeroDivisionError('a bug')", 1)])
def test_cli_exit_code_survives_an_interrupt_caught_in_generated_code(tmp_path, how, code):
    # A Ctrl-C that lands in the code a dataclass or namedtuple generates (exec() of a
    # string) while a library is imported sets CPython's "unhandled KeyboardInterrupt"
    # flag even when the program catches it; `python -m` then ended the process with
    # SIGINT (returncode -2) whatever the exit code: the flaky case of
    # test_cli_stops_on_signal[2-None] (SIGINT at 0.5 s, during the imports)
    # (here main() stands for a command whose imports were interrupted that way: it
    # reports the Ctrl-C and returns 130, or the package's lazy import does and exits
    # with 130; any later exec() of a string, e.g. an import that builds a dataclass,
    # would clear the flag again)
    (tmp_path / "caught_then_cli.py").write_text(
        "from fchv_dae import cli\n"
        "def main(argv=None):\n"
        "    try:\n"
        "        exec('raise KeyboardInterrupt')  # as in a dataclass's generated code\n"
        "    except KeyboardInterrupt:\n"
        f"        {how}\n"
        "cli.main = main\n"
        "cli.run()\n")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(REPO), str(tmp_path)]))
    run = subprocess.run([sys.executable, "-m", "caught_then_cli"], cwd=tmp_path, env=env,
                         capture_output=True, text=True, timeout=60)
    assert run.returncode == code, (run.returncode, run.stderr)
    assert ("ZeroDivisionError: a bug" in run.stderr) == (code == 1)  # a bug's traceback


@pytest.mark.parametrize("exc", [RuntimeError("Error in Function::call for 'dae': res failed: "
                                              "KeyboardInterrupt"),
                                 SystemError("<function DM.__array__> returned a result with "
                                             "an exception set")])
def test_cli_recognises_an_interrupt_a_library_wrapped(monkeypatch, capsys, exc):
    from fchv_dae import cli

    def wrapped(*a, **k):
        if isinstance(exc, SystemError):
            try:
                raise KeyboardInterrupt
            except KeyboardInterrupt:
                raise exc  # noqa: B904 - its context is the interrupt, as in CasADi
        raise exc

    monkeypatch.setattr(fd, "simulate", wrapped)
    assert cli.main(["simulate", "--cycle", "ECE15"]) == 130
    assert capsys.readouterr().err == "interrupted (Ctrl-C): stopped\n"


def test_cli_keeps_the_traceback_of_a_bug(monkeypatch):
    from fchv_dae import cli

    def bug(*a, **k):
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr(fd, "simulate", bug)
    with pytest.raises(ZeroDivisionError):
        cli.main(["simulate", "--cycle", "ECE15"])


def test_second_signal_is_delivered_at_once():
    with pytest.raises(KeyboardInterrupt):
        with interrupts.deferred():
            os.kill(os.getpid(), signal.SIGINT)
            assert interrupts.pending()  # the first one waits for a safe point
            os.kill(os.getpid(), signal.SIGINT)  # the second one does not
            raise AssertionError("not reached")  # pragma: no cover
    assert not interrupts.pending()
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_ignored_signal_stays_ignored():
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        with interrupts.deferred():
            assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
            os.kill(os.getpid(), signal.SIGINT)
            interrupts.check()
        assert not interrupts.pending()
    finally:
        signal.signal(signal.SIGINT, old)


def test_a_signal_during_the_build_is_not_lost_in_a_library(monkeypatch, tmp_path):
    # Ctrl-C while a model is flattened: a library that swallows exceptions where the
    # KeyboardInterrupt lands (an import's weakref callback did: a cold `fchv simulate`
    # then ran to the end with exit code 0) must not lose it
    from fchv_dae.components.electrical import Resistor

    monkeypatch.setenv("FCHV_DAE_CACHE", str(tmp_path))
    real = Resistor.equations

    def swallowing(self):
        try:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)  # (the signal's handler runs in here)
        except BaseException:  # noqa: BLE001 - what the library does
            pass
        return real(self)

    monkeypatch.setattr(Resistor, "equations", swallowing)
    with pytest.raises(KeyboardInterrupt):
        compile_model(_fold_circuit())
    assert list(tmp_path.glob("*.pkl")) == []  # nothing half-built was kept


def test_an_interrupted_compile_is_tried_again_by_the_next_run(monkeypatch, tmp_path):
    # Ctrl-C while the C library compiles stops that run; the next run in the same
    # process (a notebook, a Dask worker) compiles it then, instead of staying on the
    # virtual machine for good (it did: the library counted as tried)
    from fchv_dae.core import SolverOptions
    from fchv_dae.core.solver import codegen

    if codegen.compiler() is None:
        pytest.skip("no C compiler")
    monkeypatch.setenv("FCHV_DAE_CACHE", str(tmp_path))
    m = compile_model(_fold_circuit(), SolverOptions(jit=True))
    real = codegen.compiled_library

    def interrupted(*a, **k):
        raise KeyboardInterrupt  # as interrupts.check() after the compiler returns

    monkeypatch.setattr(codegen, "compiled_library", interrupted)
    t = np.linspace(0.0, 0.5, 6)
    with pytest.raises(KeyboardInterrupt):
        m.simulate(t)
    assert not m._steppers
    monkeypatch.setattr(codegen, "compiled_library", real)
    m.simulate(t)
    assert m._steppers and m._settle.f.is_a("External")


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_an_interrupt_during_a_lazy_import_exits_with_its_code(monkeypatch, capsys, sig, code):
    # `fchv` imports the package's submodules on first use (fchv_dae.__getattr__); an
    # interrupt there is reported with one line and its exit code (SIGTERM exited 130)
    import importlib

    from fchv_dae.errors import Interrupted

    def interrupted(name, package=None):
        raise KeyboardInterrupt if sig == signal.SIGINT else Interrupted(sig, "terminated")

    monkeypatch.setattr(sys, "argv", ["fchv", "simulate"])
    monkeypatch.setattr(importlib, "import_module", interrupted)
    with pytest.raises(SystemExit) as info:
        fd.__getattr__("vehicles")
    assert info.value.code == code
    name = "Ctrl-C" if sig == signal.SIGINT else "SIGTERM"
    assert capsys.readouterr().err == f"interrupted ({name}): stopped\n"


def test_an_inherited_ignored_ctrl_c_stays_ignored_by_simulate_and_study_run(tmp_path):
    # `nohup` and a shell's background jobs start a command with SIGINT ignored (SIG_IGN);
    # `simulate` kept it so, `study run` replaced it ~2 s in and stopped at a Ctrl-C
    # meant for the shell's foreground job. Both keep it now (POSIX's convention).
    from tests.robust import big_writes

    env = dict(os.environ, PYTHONPATH=str(REPO), PYTHONUNBUFFERED="1", FCHV_FAKE_DELAY="0.05")
    toml = tmp_path / "big.toml"
    big_writes.study_toml(toml)
    commands = {"simulate": ([sys.executable, "-m", "fchv_dae.cli", "simulate", "--cycle",
                              "ECE15", "--out", "s.nc"], "ECE15"),
                "study": ([sys.executable, "-m", "tests.robust.big_writes", "study", str(toml),
                           "big.nc"], "evaluating")}
    procs = {}
    for name, (cmd, _) in commands.items():
        procs[name] = subprocess.Popen(cmd, cwd=tmp_path, env=env, text=True,
                                       stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                       preexec_fn=lambda: signal.signal(signal.SIGINT,
                                                                        signal.SIG_IGN))
    for name, proc in procs.items():
        line = ""
        while commands[name][1] not in line:  # running now (imports done)
            line = proc.stdout.readline()
            assert line, proc.communicate(timeout=60)
        for _ in range(3):
            proc.send_signal(signal.SIGINT)
            time.sleep(0.05)
    for name, proc in procs.items():
        out, err = proc.communicate(timeout=120)
        assert proc.returncode == 0 and "interrupted" not in err, (name, err[-300:])
    assert (tmp_path / "s.nc").is_file() and (tmp_path / "big.nc").is_file()
