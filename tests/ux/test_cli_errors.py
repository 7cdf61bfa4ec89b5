"""CLI frictions of issue #15, item 7 (the parts not about output paths):
one-line errors, did-you-mean, ``params`` header and filter, no BrokenPipeError,
errors in CLI spelling."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from fchv_dae import cli

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("argv, needle", [
    (["inspect", "--mode", "Foo"], "unknown mode 'Foo' (modes: Start, "),
    (["inspect", "--mode", "crusie"], "did you mean Cruise?"),
    (["inspect", "--component", "batery"], "unknown component 'batery'; did you mean battery?"),
    (["params", "--filter", "nothing_like_this"], "matches no parameter"),
])
def test_one_line_errors(argv, needle, capsys):
    assert cli.main(argv) == 2
    out = capsys.readouterr()
    assert needle in out.err
    assert len(out.err.strip().splitlines()) == 1 and out.out == ""


def test_mode_names_come_from_the_model(capsys):
    assert cli.main(["inspect", "--mode", "cruise", "--component", "hcu"]) == 0
    assert "mode cruise" in capsys.readouterr().out


def test_params_header_and_case_insensitive_filter(capsys):
    assert cli.main(["params", "--filter", "HCU.P_TH"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].split()[:5] == ["parameter", "default", "unit", "bounds", "description"]
    assert lines[1].startswith("hcu.p_threshold ") and len(lines) == 2


def test_no_broken_pipe_when_the_reader_goes_away():
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    p = subprocess.Popen([sys.executable, "-m", "fchv_dae.cli", "params"], env=env,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    p.stdout.close()  # like `| head` that has already exited
    err = p.stderr.read().decode()
    p.wait(timeout=120)
    assert "BrokenPipeError" not in err and err == ""


def test_csv_errors_speak_cli(tmp_path, capsys):
    csv = tmp_path / "c.csv"
    csv.write_text("time,speed\n0,0\n10,5\n20,0\n")
    assert cli.main(["simulate", "--cycle", str(csv)]) == 2
    err = capsys.readouterr().err
    assert "--speed-unit m/s, km/h or mph" in err and "speed_unit=" not in err
    # and the option it names exists
    assert cli.main(["simulate", "--cycle", str(csv), "--speed-unit", "m/s", "-q"]) == 0


def test_unknown_cycle_points_to_the_cli_option(capsys):
    assert cli.main(["simulate", "--cycle", "FOO"]) == 2
    err = capsys.readouterr().err
    assert "pass its CSV path to --cycle" in err and "from_csv(" not in err


def test_for_cli_rewrites_python_arguments():
    assert cli.for_cli("output_step = -1 must be a positive number of seconds") == \
        "--step -1 must be a positive number of seconds"
    assert "drop --speed-unit" in cli.for_cli("contradicts it; drop speed_unit or rename")


def test_the_command_exits_with_the_code_of_main(tmp_path):
    # `fchv` (cli.run) exits with main's code after freezing the garbage collector for
    # a fast shutdown: an error is still code 2 and one line, a success 0 with its output
    import subprocess
    import sys

    def fchv(*argv):
        return subprocess.run([sys.executable, "-m", "fchv_dae.cli", *argv], cwd=tmp_path,
                              capture_output=True, text=True, timeout=300)

    bad = fchv("simulate", "--cycle", "no-such-cycle")
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1, bad.stderr
    ok = fchv("simulate", "--cycle", "ECE15", "--out", "e.nc", "-q")
    assert ok.returncode == 0 and (tmp_path / "e.nc").stat().st_size > 0, ok.stderr
