"""Conventional netCDF (issue #15, item 6): CF-1.8 global attributes, units and
long_name on every numeric variable, the right n_algebraics, signal aliases in
their physical unit, friendly variables first, compressed files."""

import datetime as dt
import os

import pytest
import xarray as xr

import fchv_dae as fd
from fchv_dae.core import save_netcdf


@pytest.fixture(scope="module")
def ece(tmp_path_factory):
    ds = fd.simulate(fd.vehicles.paper_fchv(), "ECE15")
    path = tmp_path_factory.mktemp("cf") / "ece.nc"
    save_netcdf(ds, path)
    with xr.open_dataset(path, decode_times=False) as back:  # the file as it is
        back.load()
    return ds, back, path


def test_global_cf_attributes(ece):
    _, back, _ = ece
    assert back.attrs["Conventions"] == "CF-1.8"
    created = dt.datetime.strptime(back.attrs["date_created"], "%Y-%m-%dT%H:%M:%SZ")
    assert abs((dt.datetime.now(dt.UTC).replace(tzinfo=None) - created).total_seconds()) < 3600
    assert "fchv-dae" in back.attrs["history"] and back.attrs["title"]


def test_units_and_long_name_on_every_numeric_variable(ece):
    _, back, _ = ece
    missing = [n for n, v in back.variables.items()
               if v.dtype.kind in "fiu" and not ({"units", "long_name"} <= set(v.attrs))]
    assert missing == []
    assert all("long_name" in v.attrs for v in back.variables.values())


def test_n_algebraics_counts_every_algebraic_unknown(ece):
    ds, _, _ = ece
    counts = fd.inspect(fd.vehicles.paper_fchv()).counts()
    # the attribute said 6 (the unknowns left to IDAS) while the model has ~70
    assert ds.attrs["n_algebraics"] == counts["algebraics"] > 60
    assert ds.attrs["n_states"] == counts["states"]
    assert 0 < ds.attrs["n_solver_algebraics"] < ds.attrs["n_algebraics"]


@pytest.mark.parametrize("name, unit", [("hcu.p_batt_dis.u", "W"), ("hcu.speed.u", "m/s"),
                                        ("hcu.p_motor.u", "W"), ("hcu.w_motor.u", "rad/s"),
                                        ("hcu.tau_ref_out.u", "N*m"), ("hcu.soc.u", "1")])
def test_signal_aliases_carry_the_physical_unit(ece, name, unit):
    assert ece[1][name].attrs["units"] == unit


def test_friendly_variables_come_first(ece):
    ds, back, _ = ece
    names = list(back.data_vars)
    assert names[:5] == ["speed", "speed_ref", "ap", "mode", "soc"]
    friendly = [n for n in names if "." not in n and not n.startswith("event_")]
    assert names[:len(friendly)] == friendly  # every friendly name before any model path
    assert {"p_friction_brake", "h2_mass", "p_fc"} <= set(friendly)


def test_compression_is_on_and_lossless(ece, tmp_path):
    ds, back, _ = ece
    assert back["speed"].encoding.get("zlib") is True
    xr.testing.assert_equal(back["p_fc"], ds["p_fc"])
    # a long result shrinks (the ECE15 file is mostly fixed metadata): 3600 samples of
    # a parameter-like constant and of a staircase, like many model variables
    import numpy as np

    t = np.arange(3600.0)
    long = xr.Dataset({"c": ("time", np.full(t.size, 0.7), {"units": "1"}),
                       "s": ("time", np.floor(t / 60.0), {"units": "1"})},
                      coords={"time": ("time", t, {"units": "s"})})
    save_netcdf(long, tmp_path / "z.nc")
    save_netcdf(long, tmp_path / "plain.nc", compress=False)
    assert os.path.getsize(tmp_path / "z.nc") < 0.5 * os.path.getsize(tmp_path / "plain.nc")


def _toy(params, cycle, vehicle, controller):
    p = params.get("hcu.p_threshold", 8000.0)
    return {"h2_consumed_g": 30 + ((p - 6500) / 1000) ** 2, "soc_initial": 0.7,
            "soc_final": 0.71, "trace_max_error_kmh": 0.01}


def test_study_archive_has_the_cf_global_attributes(tmp_path):
    from fchv_dae import study

    spec = study.Study.from_text('''
[study]
name = "cf"
vehicle = "paper_fchv"
cycles = ["ECE15"]
[variables]
"hcu.p_threshold" = { min = 2000.0, max = 10000.0 }
[objective]
minimize = "h2_consumed_g"
[[constraints]]
name = "soc"
expr = "soc_final - soc_initial >= 0"
[design]
points = 4
seed = 1
''')
    study.run_study(spec, tmp_path / "a.nc", evaluate=_toy)
    with xr.open_dataset(tmp_path / "a.nc") as back:
        assert back.attrs["Conventions"].startswith("CF-1.")
        dt.datetime.fromisoformat(back.attrs["date_created"].replace("Z", "+00:00"))
        assert "fchv-dae" in back.attrs["history"]
        assert all("long_name" in v.attrs for v in back.variables.values())
