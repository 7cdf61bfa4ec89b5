"""`fchv study run | show | plot` end to end on a tiny real study (ECE-15, 3 runs)."""

import textwrap

import pytest
import xarray as xr

import fchv_dae as fd
from fchv_dae import cli

TINY = textwrap.dedent("""
    [study]
    name = "tiny"
    vehicle = "paper_fchv"
    cycles = ["ECE15"]

    [variables]
    "hcu.v_threshold" = { min = 2.0, max = 12.0 }

    [objective]
    minimize = "h2_consumed_g"

    [[constraints]]
    expr = "soc_final - soc_initial >= -0.05"

    [design]
    method = "full-factorial"
    model = "quadratic"
    levels = 3

    [optimizer]
    method = "sqp"
""")


def test_study_cli_run_show_plot(tmp_path, capsys):
    toml = tmp_path / "tiny.toml"
    toml.write_text(TINY)
    nc, png = tmp_path / "tiny.nc", tmp_path / "tiny.png"
    assert cli.main(["study", "run", str(toml), "-o", str(nc), "--no-progress"]) == 0
    assert "wrote" in capsys.readouterr().out
    with xr.open_dataset(nc) as ds:
        assert (ds["status"].values == "ok").all() and ds["status"].size == 3
        v_opt = float(ds["optimum"].values.ravel()[0])
        h2_confirmed = float(ds["objective_confirmed"].values.ravel()[0])
    # the archived confirmation is the simulator's own figure at the optimum
    again = fd.simulate(fd.vehicles.paper_fchv(), "ECE15", params={"hcu.v_threshold": v_opt})
    assert h2_confirmed == pytest.approx(again.attrs["h2_consumed_g"], rel=1e-9)
    assert 2.0 <= v_opt <= 12.0
    assert cli.main(["study", "show", str(nc)]) == 0
    assert "Runs: 3 ok, 0 failed" in capsys.readouterr().out
    assert cli.main(["study", "plot", str(nc), "-o", str(png)]) == 0
    assert png.read_bytes()[:4] == b"\x89PNG"


def test_study_cli_bad_file_is_a_clear_error(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text(TINY.replace('"hcu.v_threshold"', '"hcu.v_treshold"'))
    assert cli.main(["study", "run", str(bad), "-o", str(tmp_path / "x.nc")]) == 2
    err = capsys.readouterr().err
    assert "hcu.v_treshold" in err and "hcu.v_threshold" in err
    assert not (tmp_path / "x.nc").exists()
