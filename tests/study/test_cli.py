"""`fchv study run | show | plot` on a tiny real study (ECE15, the simulator itself)."""

from __future__ import annotations

import shutil

from fchv_dae.cli import main

STUDY = """
[study]
name = "cli-tiny"
vehicle = "paper_fchv"
cycles = ["ECE15"]
[variables]
"hcu.p_threshold" = { min = 4000.0, max = 10000.0 }   # power-demand threshold [W]
[fixed]
"battery.soc0" = 0.7
[objective]
minimize = "h2_consumed_g"
[[constraints]]
name = "soc-recovery"
expr = "soc_final - soc_initial >= 0"
[design]
points = 4
levels = 4
"""


def test_run_show_plot(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "tiny.toml").write_text(STUDY)
    assert main(["study", "run", "tiny.toml"]) == 0
    out = capsys.readouterr().out
    assert "failed 0, invalid 0" in out and "wrote tiny.nc" in out
    assert "optimum: hcu.p_threshold = " in out and " W" in out
    assert main(["study", "show", "tiny.nc"]) == 0
    assert "baseline (defaults): minimize h2_consumed_g = " in capsys.readouterr().out
    # a folder name with a dot: the figure goes beside the archive, not to ./run.png
    (tmp_path / "run.v2").mkdir()
    shutil.copy("tiny.nc", "run.v2/paper")
    assert main(["study", "plot", "run.v2/paper"]) == 0
    assert (tmp_path / "run.v2" / "paper.png").stat().st_size > 10_000
    assert not (tmp_path / "run.png").exists()


def test_errors_are_one_line_with_exit_code_2(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "tiny.toml").write_text(STUDY)
    assert main(["study", "run", "tiny.toml", "--out", "missing/dir/x.nc"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: StudyError: --out") and "does not exist" in err
    assert not (tmp_path / "missing").exists()
    (tmp_path / "sim.nc").write_bytes(b"")
    assert main(["study", "show", "sim.nc"]) == 2
    assert "cannot be read" in capsys.readouterr().err
    assert main(["study", "show", "tiny.toml"]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
