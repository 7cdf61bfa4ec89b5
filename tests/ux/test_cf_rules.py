"""The CF-1.8 rules the IOOS compliance checker found broken in the package's files
(issue #29 item 6), written as tests (the checker, compliance-checker 6.1, needs
cf-units, pyproj and shapely: too heavy for the test extra; run by hand it reports
no errors on these files, docs/netcdf.md).

Rules: a time coordinate has ``<unit> since <date>`` units, ``standard_name`` and
no fill value (CF 4.4, 5.1); bounds have no fill value and no ``long_name`` or
``units`` of their own (7.1); with ``cf_names`` every variable and global attribute
name is letters, digits and underscores (2.3); no int64 (netCDF-3-era readers);
and the package reads either form back to the Dataset it saved.
"""

import re

import netCDF4
import pytest
import xarray as xr

import fchv_dae as fd
from fchv_dae.core.results import FILE_TIME_UNITS, load_netcdf, save_netcdf

#: CF 4.4 / UDUNITS reference-time units, as the checker matches them
_TIME_UNITS = re.compile(r"^(?:day|d|hour|hr|h|minute|min|second|s)s? since \d{4}-\d\d-\d\d")
#: CF 2.3 names
_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")


@pytest.fixture(scope="module")
def runs():
    veh = fd.vehicles.paper_fchv()
    return {"simulation": fd.simulate(veh, "ECE15"), "dp": fd.optimal(veh, "ECE15")}


def _file(runs, tmp_path, kind, cf_names):
    path = tmp_path / f"{kind}.nc"
    save_netcdf(runs[kind], path, cf_names=cf_names)
    return path


@pytest.mark.parametrize("kind", ["simulation", "dp"])
@pytest.mark.parametrize("cf_names", [False, True])
def test_time_coordinates_and_bounds_follow_cf(runs, tmp_path, kind, cf_names):
    with netCDF4.Dataset(_file(runs, tmp_path, kind, cf_names)) as nc:
        time = nc.variables["time"]
        assert _TIME_UNITS.match(time.units) and time.units == FILE_TIME_UNITS
        assert time.standard_name == "time" and "_FillValue" not in time.ncattrs()
        for var in nc.variables.values():
            assert getattr(var.dtype, "str", "")[1:] != "i8", var.name  # no int64 (str: VLEN)
            if "bounds" in var.ncattrs():
                b = nc.variables[var.bounds]
                assert not {"_FillValue", "long_name", "units"} & set(b.ncattrs()), b.name
            if var.name != "time" and "since" in getattr(var, "units", ""):
                assert var.units == time.units, var.name  # one reference for every time


@pytest.mark.parametrize("kind", ["simulation", "dp"])
def test_cf_names_are_cf_safe_and_keep_the_model_path(runs, tmp_path, kind):
    with netCDF4.Dataset(_file(runs, tmp_path, kind, True)) as nc:
        bad = [n for n in [*nc.variables, *nc.ncattrs()] if not _NAME.match(n)]
        assert bad == []
        if kind == "simulation":
            assert nc.variables["stack__v_act"].fchv_dae_name == "stack.v_act"
            assert "energy_stack__e_h2_J" in nc.ncattrs()


@pytest.mark.parametrize("kind", ["simulation", "dp"])
@pytest.mark.parametrize("cf_names", [False, True])
def test_the_package_reads_either_form_back(runs, tmp_path, kind, cf_names):
    ds = runs[kind]
    back = load_netcdf(_file(runs, tmp_path, kind, cf_names))
    xr.testing.assert_identical(ds, back)
    # and the saved Dataset is not touched by the saving
    assert ds["time"].attrs["units"] == "s" and "stack__v_act" not in ds


def test_xarray_alone_reads_seconds_without_decoding(runs, tmp_path):
    path = _file(runs, tmp_path, "simulation", False)
    with xr.open_dataset(path, decode_times=False) as raw:
        assert raw["time"].values[-1] == runs["simulation"]["time"].values[-1] == 195.0


def test_simulation_and_dp_files_share_names_and_units(runs):
    sim, dp = runs["simulation"], runs["dp"]
    assert sim["h2_mass"].attrs["units"] == dp["h2_mass"].attrs["units"] == "kg"
    # the same hydrogen in the attributes and the variables of the DP (kg vs g)
    assert float(dp["h2_mass"][-1]) * 1e3 == pytest.approx(dp.attrs["h2_consumed_g"],
                                                           rel=1e-12)
    assert "parameters" in sim.attrs and "parameters" in dp.attrs
    assert "parameter_values" not in dp.attrs


def test_a_name_taken_twice_is_refused(tmp_path):
    ds = xr.Dataset({"a.b": ("time", [1.0]), "a__b": ("time", [2.0])},
                    coords={"time": ("time", [0.0], {"units": "s"})})
    with pytest.raises(ValueError, match="'a.b'.*'a__b' is taken"):
        save_netcdf(ds, tmp_path / "x.nc", cf_names=True)
    assert not (tmp_path / "x.nc").exists()


def test_cli_writes_cf_names(tmp_path, capsys):
    from fchv_dae.cli import main

    out = tmp_path / "a.nc"
    assert main(["simulate", "--cycle", "ECE15", "--cf-names", "--out", str(out), "-q"]) == 0
    with netCDF4.Dataset(out) as nc:
        assert "stack__v_act" in nc.variables
    # fchv export reads it back by its model paths
    csv = tmp_path / "a.csv"
    assert main(["export", str(out), "--out", str(csv), "-q"]) == 0
    assert "stack.v_act" in csv.read_text().splitlines()[0]
