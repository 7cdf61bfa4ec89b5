"""Saved runs are first-class: `fchv plot run.nc ...`, `fchv export run.nc`,
`fchv optimal --plot`, and fd.plot of a DP result."""

import importlib
import sys

import numpy as np
import pandas as pd
import pytest
import xarray as xr

import fchv_dae as fd
from fchv_dae import cli
from fchv_dae.export import table


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    """A simulation and a DP optimum on ECE15, saved by the CLI (the DP with --plot)."""
    folder = tmp_path_factory.mktemp("saved")
    run, dp, png = folder / "run.nc", folder / "dp.nc", folder / "dp.png"
    assert cli.main(["-q", "simulate", "--cycle", "ECE15", "--out", str(run)]) == 0
    assert cli.main(["-q", "optimal", "--cycle", "ECE15", "--out", str(dp),
                     "--plot", str(png)]) == 0
    return folder, run, dp, png


def _load(path):
    return fd.core.load_netcdf(path)


def _one_error(capsys, kind="OutputError"):
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"error: {kind}"), err
    return err


def test_plot_of_a_dp_result(saved):
    # drawn over `time` (196 points), the per-step powers (195) failed with
    # "x and y must have same first dimension (196,) (195,)"
    dp = _load(saved[2])
    fig = fd.plot(dp)
    lengths = {len(line.get_xdata()) for ax in fig.axes for line in ax.get_lines()
               if len(line.get_xdata()) > 2}
    assert lengths == {dp.sizes["time"], dp.sizes["step"]}
    # the DP's hydrogen is in g (a simulation's in kg): both drawn in g
    fuel = fd.vehicles.presentation(dp).fuel
    top = max(float(np.nanmax(line.get_ydata())) for ax in fig.axes for line in ax.get_lines()
              if "consumed" in ax.get_ylabel() or fuel.symbol in ax.get_ylabel())
    assert top == pytest.approx(dp.attrs[f"{fuel.key}_consumed_g"], rel=1e-9)


def test_optimal_writes_its_figure(saved):
    assert saved[3].read_bytes()[:4] == b"\x89PNG"
    assert not list(saved[0].glob(".*tmp*"))


@pytest.mark.parametrize("where", ["folder", "nodir", "format"])
def test_optimal_plot_checked_before_the_dp(where, tmp_path, monkeypatch, capsys):
    module = importlib.import_module("fchv_dae.optimal")
    monkeypatch.setattr(module, "optimal", lambda *a, **k: pytest.fail("ran"))
    path = {"folder": tmp_path, "nodir": tmp_path / "no" / "dp.png",
            "format": tmp_path / "dp.xyz"}[where]
    assert cli.main(["optimal", "--cycle", "ECE15", "--plot", str(path)]) == 2
    _one_error(capsys)


def test_plot_one_and_several_saved_runs(saved, capsys):
    folder, run, dp, _ = saved
    out = folder / "both.svg"
    assert cli.main(["plot", str(run), str(dp), "--out", str(out), "--labels", "HCU,DP",
                     "--title", "two"]) == 0
    assert capsys.readouterr().out == f"wrote {out}\n"
    text = out.read_text()
    assert "HCU" in text and "DP" in text
    assert cli.main(["-q", "plot", str(run)]) == 0  # default: beside the run, .png
    assert (folder / "run.png").read_bytes()[:4] == b"\x89PNG"


def test_plot_errors(saved, tmp_path, capsys):
    _, run, dp, _ = saved
    no_time = tmp_path / "scalar.nc"
    xr.Dataset({"a": 1.0}).to_netcdf(no_time)
    not_nc = tmp_path / "notes.nc"
    not_nc.write_text("hello")
    cases = [
        ([str(run), "--out", str(tmp_path)], "existing folder"),
        ([str(run), "--out", str(tmp_path / "no" / "x.png")], "does not exist"),
        ([str(run), "--out", str(tmp_path / "x.nc")], "unknown figure format"),
        ([str(tmp_path / "missing.nc"), "--out", str(tmp_path / "x.png")], "does not exist"),
        ([str(tmp_path), "--out", str(tmp_path / "x.png")], "is a folder"),
        ([str(not_nc), "--out", str(tmp_path / "x.png")], "not a readable netCDF"),
        ([str(no_time), "--out", str(tmp_path / "x.png")], "not a saved run"),
    ]
    for args, message in cases:
        assert cli.main(["plot", *args]) == 2, args
        assert message in _one_error(capsys), args
    assert cli.main(["plot", str(run), str(dp), "--labels", "one",
                     "--out", str(tmp_path / "x.png")]) == 2
    assert "1 labels for 2 runs" in _one_error(capsys, "FchvError")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.nc", "scalar.nc"]


def _unit_free(columns):
    return {c.split(" [")[0]: c for c in columns}


def test_csv_round_trip_of_a_simulation(saved, tmp_path, capsys):
    _, run, _, _ = saved
    out = tmp_path / "run.csv"
    assert cli.main(["export", str(run), "--out", str(out)]) == 0
    assert capsys.readouterr().out == f"wrote {out}\n"
    back = pd.read_csv(out)
    ds = _load(run)
    names = _unit_free(back.columns)
    assert back.columns[0] == "time [s]"
    assert f"speed [{ds['speed'].attrs['units']}]" in back.columns
    np.testing.assert_array_equal(back["time [s]"].to_numpy(), ds["time"].to_numpy())
    for var in ds.data_vars:
        if ds[var].dims == ("time",):
            np.testing.assert_array_equal(back[names[var]].to_numpy(), ds[var].to_numpy(),
                                          err_msg=var)
    flags = [v for v in ds.data_vars if "flag_meanings" in ds[v].attrs]
    assert flags and all(f"{v}_name" in back.columns for v in flags)


def test_csv_of_a_dp_result_puts_steps_on_their_start(saved, tmp_path):
    _, _, dp_path, _ = saved
    dp = _load(dp_path)
    out = tmp_path / "dp.csv"
    assert cli.main(["-q", "export", str(dp_path), "--format", "csv", "--out", str(out)]) == 0
    back = pd.read_csv(out)
    names = _unit_free(back.columns)
    assert len(back) == dp.sizes["time"]
    for var in dp.data_vars:
        col = back[names[var]].to_numpy() if var in names else None
        if dp[var].dims == ("step",):
            np.testing.assert_array_equal(col[:-1], dp[var].to_numpy(), err_msg=var)
            assert np.isnan(col[-1])
        elif dp[var].dims == ("time",):
            np.testing.assert_array_equal(col, dp[var].to_numpy(), err_msg=var)
    assert "step_time_bounds" not in names and "step_time" not in names


def test_export_default_name_and_parquet(saved, capsys):
    pytest.importorskip("pyarrow")
    folder, run, _, _ = saved
    assert cli.main(["-q", "export", str(run), "--format", "parquet"]) == 0
    back = pd.read_parquet(folder / "run.parquet")
    ds = _load(run)
    np.testing.assert_array_equal(back["time [s]"].to_numpy(), ds["time"].to_numpy())
    with pytest.warns(fd.errors.FchvWarning, match="over event"):
        assert len(back.columns) == len(table(ds).columns)


def test_export_errors(saved, tmp_path, monkeypatch, capsys):
    _, run, _, _ = saved
    cases = [
        ([str(run), "--out", str(tmp_path)], "existing folder"),
        ([str(run), "--out", str(tmp_path / "no" / "x.csv")], "does not exist"),
        ([str(run), "--format", "csv", "--out", str(tmp_path / "x.parquet")], "format is csv"),
        ([str(tmp_path / "missing.nc"), "--out", str(tmp_path / "x.csv")], "does not exist"),
        ([str(run), "--out", str(run)], "the run itself"),
    ]
    for args, message in cases:
        assert cli.main(["export", *args]) == 2, args
        assert message in _one_error(capsys), args
    monkeypatch.setitem(sys.modules, "pyarrow", None)  # not installed
    assert cli.main(["export", str(run), "--out", str(tmp_path / "x.parquet")]) == 2
    assert "pip install pyarrow" in _one_error(capsys)
    assert not list(tmp_path.iterdir())
