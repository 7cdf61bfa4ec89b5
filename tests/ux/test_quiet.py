"""A quiet solver by default (issue #15, item 1): a UDDS run writes nothing to
stderr (it printed "The linesearch algorithm failed with too small a step." six
times); ``-v`` shows the fchv_dae log, ``-q`` prints nothing on success."""

import logging
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def _fchv(*args, cwd=None):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, "-m", "fchv_dae.cli", *args], capture_output=True,
                          text=True, env=env, cwd=cwd, timeout=300)


def test_udds_run_writes_nothing_to_stderr():
    r = _fchv("simulate", "--cycle", "UDDS")
    assert r.returncode == 0, r.stderr
    assert "hydrogen consumed" in r.stdout
    assert r.stderr == ""


def test_quiet_prints_nothing_and_verbose_shows_the_log(tmp_path):
    r = _fchv("simulate", "--cycle", "ECE15", "--quiet", "--out", "e.nc", cwd=tmp_path)
    assert r.returncode == 0 and r.stdout == "" and r.stderr == ""
    assert (tmp_path / "e.nc").exists()
    r = _fchv("-v", "simulate", "--cycle", "ECE15")
    assert r.returncode == 0
    assert "fchv_dae: simulating paper_fchv on ECE15" in r.stderr


def test_solver_text_goes_to_the_solver_logger(caplog):
    from fchv_dae.log import solver_output

    before = sys.stderr
    with caplog.at_level(logging.DEBUG, logger="fchv_dae.solver"):
        with solver_output():
            print("The linesearch algorithm failed with too small a step.", file=sys.stderr)
    assert [r.getMessage() for r in caplog.records] == [
        "The linesearch algorithm failed with too small a step."]
    assert sys.stderr is before


def test_other_threads_write_through(capsys):
    import threading

    from fchv_dae.log import solver_output

    with solver_output():
        t = threading.Thread(target=lambda: print("from another thread", file=sys.stderr))
        t.start()
        t.join()
    assert "from another thread" in capsys.readouterr().err


@pytest.mark.parametrize("argv", [["-q", "cycles"], ["cycles", "-q"]])
def test_quiet_goes_before_or_after_the_command(argv):
    from fchv_dae import cli

    args = cli.build_parser().parse_args(argv)
    assert args.quiet is True
