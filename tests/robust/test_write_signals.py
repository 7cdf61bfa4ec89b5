"""Ctrl-C and SIGTERM while a result is written: the write finishes or is abandoned,
then the command stops with one line and exit 130/143; never a hang (the old
`fchv simulate` slept forever in xarray's lock after 9 of 75 signals), never a
temporary file left, never a half-written file. For a simulation (`--out` of a
7 MB ECE15 run at a 0.02 s step), a DP result and a study archive."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
import xarray as xr

import fchv_dae as fd
from tests.robust import big_writes

REPO = Path(__file__).resolve().parents[2]
INT, TERM = signal.SIGINT, signal.SIGTERM
STOPPED = {INT: "interrupted (Ctrl-C): stopped", TERM: "interrupted (SIGTERM): stopped"}


@pytest.fixture(scope="module", autouse=True)
def compiled_model():
    # the subprocesses share this session's model cache; built once here, not in each
    fd.simulate(fd.vehicles.paper_fchv(), "ECE15", variables=[])


def _signal_when(cmd, cwd, marker, sig, delay, preexec=None, then=()):
    """Start ``cmd``, wait for ``marker`` (a stdout line holding it; ``None``: a
    temporary file in ``cwd``, the write has begun), sleep ``delay`` s, send ``sig``
    (and each ``(delay, sig)`` of ``then`` after it); ``(rc, stdout, stderr)``, rc
    ``"hung"`` if the process had not ended 60 s later."""
    env = dict(os.environ, PYTHONPATH=str(REPO), PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(cmd, cwd=cwd, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, preexec_fn=preexec)
    seen = []
    if marker is None:  # (the output is a few lines: the pipe holds it meanwhile)
        while not _temporaries(Path(cwd)) and proc.poll() is None:
            time.sleep(0.001)
        assert proc.poll() is None, proc.communicate(timeout=60)
    else:
        for line in proc.stdout:
            seen.append(line)
            if marker in line:
                break
        assert seen and marker in seen[-1], (seen, proc.communicate(timeout=60))
    time.sleep(delay)
    proc.send_signal(sig)
    for pause, more in then:
        time.sleep(pause)
        if proc.poll() is None:
            proc.send_signal(more)
    try:
        out, err = proc.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
        return "hung", "".join(seen) + out, err
    return proc.returncode, "".join(seen) + out, err


def _temporaries(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if ".tmp" in p.name)


def _in_parallel(jobs):
    with ThreadPoolExecutor(max_workers=3) as pool:
        return list(pool.map(lambda job: job(), jobs))


# (signal, seconds after the write began: its temporary file exists); an ECE15 run at a
# 0.02 s step writes 7 MB in ~0.8 s on this 2-core machine: the last moment leaves a
# margin of 2.7x
MOMENTS = [(INT, 0.0), (TERM, 0.06), (INT, 0.13), (TERM, 0.21), (INT, 0.3)]


def test_simulate_stops_cleanly_at_any_moment_of_its_write(tmp_path):
    def job(k, sig, delay):
        folder = tmp_path / f"run{k}"
        folder.mkdir()
        cmd = [sys.executable, "-m", "fchv_dae.cli", "simulate", "--cycle", "ECE15",
               "--step", "0.02", "--out", "run.nc"]
        # three of a kind 40 ms apart (a user pressing Ctrl-C again, a supervisor
        # repeating SIGTERM): all wait for the write, the first one stops the command
        return (k, sig, delay, folder, *_signal_when(cmd, folder, None, sig, delay,
                                                     then=[(0.04, sig), (0.04, sig)]))

    results = _in_parallel([lambda k=k, s=s, d=d: job(k, s, d)
                            for k, (s, d) in enumerate(MOMENTS)])
    inside = 0
    for k, sig, delay, folder, rc, out, err in results:
        where = (k, sig.name, delay, rc, err[-300:])
        assert rc != "hung", where
        assert _temporaries(folder) == [], where
        lines = [ln for ln in err.splitlines() if "linesearch" not in ln]
        if rc in (0, -sig):  # the signal came after the command had ended: file complete
            assert "wrote run.nc" in out, where
            with xr.open_dataset(folder / "run.nc") as ds:
                assert ds.sizes["time"] == 9751
            continue
        inside += 1
        assert rc == 128 + sig and lines == [STOPPED[sig]], where
        assert not (folder / "run.nc").exists() and "wrote" not in out, where  # abandoned
    assert inside >= len(MOMENTS) // 2, inside  # most signals landed inside the write


# the worst moment, made certain: the process signals itself while xarray holds a file
# lock to write a variable's values (tests/robust/big_writes.py; each of these hung
# the old code for ever)
WORST = [("simulate", "TERM"), ("optimal", "INT,INT")]


def test_a_signal_inside_the_netcdf_library_waits_for_the_write(tmp_path):
    def job(what, inject):
        folder = tmp_path / what
        folder.mkdir()
        args = (["cli", "simulate", "--cycle", "ECE15", "--out", "r.nc"] if what == "simulate"
                else ["optimal", "r.nc"])
        cmd = [sys.executable, "-m", "tests.robust.big_writes", "--inject", inject, *args]
        env = dict(os.environ, PYTHONPATH=str(REPO))
        try:
            run = subprocess.run(cmd, cwd=folder, env=env, capture_output=True, text=True,
                                 timeout=60)
        except subprocess.TimeoutExpired:
            return what, inject, folder, "hung", "", ""
        return what, inject, folder, run.returncode, run.stdout, run.stderr

    for what, inject, folder, rc, out, err in _in_parallel(
            [lambda w=w, i=i: job(w, i) for w, i in WORST]):
        sig = getattr(signal, f"SIG{inject.split(',')[0]}")
        where = (what, inject, rc, err[-300:])
        assert "injected" in out, where  # the signal came inside the write
        assert rc == 128 + sig, where
        lines = [ln for ln in err.splitlines() if "linesearch" not in ln]
        assert lines == [STOPPED[sig]], where
        assert _temporaries(folder) == [] and not (folder / "r.nc").exists(), where


def test_study_archive_survives_ctrl_c_twice_during_its_merge(tmp_path):
    # the first Ctrl-C stops a study at its next safe point, a second one at once,
    # except inside a write: there both wait for the merge's end (a second Ctrl-C in the
    # netCDF library hung it as it hung `simulate`); the archive is complete
    from fchv_dae.study import load

    toml = tmp_path / "big.toml"
    big_writes.study_toml(toml)
    cmd = [sys.executable, "-m", "tests.robust.big_writes", "--inject", "INT,INT", "study",
           str(toml), "big.nc"]
    try:
        run = subprocess.run(cmd, cwd=tmp_path, env=dict(os.environ, PYTHONPATH=str(REPO)),
                             capture_output=True, text=True, timeout=60)
    except subprocess.TimeoutExpired:
        pytest.fail("the study hung")
    assert "injected" in run.stdout and run.returncode == 130, run.stderr[-400:]
    # the signals came after the last run: said so, not "12 of 12 runs"
    assert run.stderr.strip().splitlines() == [
        "interrupted after all 12 runs, before the study's results were complete; run "
        "the same command to finish them (no run is repeated)"], run.stderr
    assert _temporaries(tmp_path) == [] and not (tmp_path / "big.nc.parts").exists()
    ds = load(tmp_path / "big.nc")  # complete, its checksum verified
    assert ds.sizes["eval"] == 12 and "energy_extra399_J" in ds
