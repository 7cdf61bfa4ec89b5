"""The defects of issue #29, item 7: each test fails on the code before its fix."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from fchv_dae import cli

ROOT = Path(__file__).resolve().parents[2]


def test_a_closed_stdout_never_loses_a_result(tmp_path):
    # `fchv simulate ... --out a.nc --plot a.png | head -1`: the files are written
    # before anything is printed, and a reader that went away does not stop the run
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    p = subprocess.Popen([sys.executable, "-m", "fchv_dae.cli", "simulate", "--cycle",
                          "ECE15", "--out", "a.nc", "--plot", "a.png"], cwd=tmp_path,
                         env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    p.stdout.close()  # like `| head -1` that has already exited
    err = p.stderr.read().decode()
    p.wait(timeout=300)
    assert "Traceback" not in err, err
    import xarray as xr

    with xr.open_dataset(tmp_path / "a.nc") as ds:
        assert ds.sizes["time"] > 100
    png = (tmp_path / "a.png").read_bytes()
    assert png.startswith(b"\x89PNG") and png.endswith(b"IEND\xaeB`\x82")


# (optimal: the same order through the same writer, 6 s; simulate in the default run)
@pytest.mark.parametrize("command", [["simulate", "--cycle", "ECE15"],
                                     pytest.param(["optimal", "--cycle", "ECE15"],
                                                  marks=pytest.mark.slow)])
def test_the_files_are_written_before_the_results_are_printed(command, tmp_path):
    # save first, then print: when the first result line reaches the reader, both files
    # are complete (before, the summary came first and the files after it)
    env = dict(os.environ, PYTHONPATH=str(ROOT), PYTHONUNBUFFERED="1")
    p = subprocess.Popen([sys.executable, "-m", "fchv_dae.cli", *command, "--out", "a.nc",
                          "--plot", "a.png"], cwd=tmp_path, env=env, text=True,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    header = p.stdout.readline()  # (printed before the run)
    first = p.stdout.readline()  # the first line of results
    there = sorted(q.name for q in tmp_path.iterdir())
    rest = p.stdout.read()  # (not communicate(): it reads past readline's buffer)
    err = p.stderr.read()
    assert p.wait(timeout=300) == 0, err
    assert "ECE15" in header and "hydrogen" in first, (header, first)
    assert there == ["a.nc", "a.png"], there
    assert rest.splitlines()[-2:] == ["wrote a.nc", "wrote a.png"]


@pytest.mark.parametrize("argv, needle", [
    (["inspect", "--plot", "."], "--plot '.' is an existing folder"),
    (["inspect", "--plot", "nodir/x.png"], "the folder"),
    (["study", "plot", "a.nc", "--out", "nodir/x.png"], "does not exist"),
    (["study", "plot", "a.nc", "--out", "x.txt"], "unknown figure format 'txt'"),
])
def test_figure_paths_are_checked_before_any_work(argv, needle, tmp_path, monkeypatch,
                                                  capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "a.nc").write_bytes(b"")  # (never read: the path is checked first)
    assert cli.main(argv) == 2
    out = capsys.readouterr()
    assert needle in out.err and len(out.err.strip().splitlines()) == 1, out.err
    assert out.out == ""


def test_setting_a_computed_variable_says_what_it_is(capsys):
    assert cli.main(["simulate", "--cycle", "ECE15", "--set", "stack.p_max=9000"]) == 2
    err = capsys.readouterr().err
    assert "'stack.p_max' is a computed variable, not a parameter: stack.p_max = " in err
    assert "set stack.i_max, stack.n_cells, stack.v_max_cell instead" in err
    assert "unknown parameter" not in err and len(err.strip().splitlines()) == 1


def test_a_small_output_limit_is_shown_with_its_digits(capsys):
    assert cli.main(["simulate", "--cycle", "ECE15", "--max-output-mb", "0.01"]) == 2
    err = capsys.readouterr().err
    assert "above the limit of 0.01 MB" in err and "about 0 MB" not in err


def test_the_package_namespace_is_clean():
    import fchv_dae as fd

    names = dir(fd)
    assert not {"sys", "types", "importlib", "annotations"} & set(names)
    assert not [n for n in names if n.startswith("_") and not n.startswith("__")]
    assert {"simulate", "cycles", "vehicles", "study", "__version__"} <= set(names)


def test_a_final_soc_at_the_charge_limit_is_reachable(capsys):
    # SOC_up = 0.8 ends the DP's SOC range; its greedy highest path ended 4e-6 below it:
    # was "soc_final = 0.8000 is not reachable ...: the reachable final SOC is
    # [0.6586, 0.8000]"
    assert cli.main(["optimal", "--cycle", "ECE15", "--soc-final", "0.8"]) == 0
    out = capsys.readouterr().out
    assert [line.split()[-2] for line in out.splitlines() if "SOC final" in line] == ["0.8000"]


def test_a_negative_corrected_hydrogen_is_explained(capsys):
    assert cli.main(["optimal", "--cycle", "ECE15", "--soc-final", "0.95"]) == 0
    lines = capsys.readouterr().out.splitlines()
    row = next(i for i, line in enumerate(lines) if "SOC-corrected" in line)
    assert float(lines[row].split()[-2]) < 0
    assert lines[row + 1].startswith("    (below 0: the battery ended with more charge")
