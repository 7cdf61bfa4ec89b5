"""Choosing the variables kept, the run's warnings, and the start check."""

import numpy as np
import pytest

import fchv_dae as fd
from fchv_dae.core import cached_model, results
from fchv_dae.errors import CycleWarning, ParameterError, TerminalEventError, TraceWarning
from fchv_dae.simulation import VEHICLE_OPTIONS


@pytest.fixture(scope="module")
def veh():
    return fd.vehicles.paper_fchv()


@pytest.fixture(scope="module")
def full(veh):
    return fd.simulate(veh, "ECE15")


def test_variables_keep_the_chosen_ones_and_the_metrics(veh, full):
    ds = fd.simulate(veh, "ECE15", variables=["p_fc", "stack.i"])
    assert "p_fc" in ds and "stack.p_elec" in ds and "stack.i" in ds
    assert "motor.tau" not in ds and "p_batt" not in ds
    assert len(ds.data_vars) < len(full.data_vars) / 4
    numeric = {k: v for k, v in full.attrs.items() if isinstance(v, (int, float))}
    assert {k: ds.attrs[k] for k in numeric} == numeric  # the same metrics, bit for bit
    np.testing.assert_array_equal(ds["p_fc"].values, full["p_fc"].values)
    # a comma-separated string (the CLI's --vars) means the same
    ds2 = fd.simulate(veh, "ECE15", variables="p_fc, stack.i")
    assert set(ds2.data_vars) == set(ds.data_vars)


def test_friction_brake_power_brings_its_sources(veh, full):
    ds = fd.simulate(veh, "ECE15", variables=["p_friction_brake"])
    np.testing.assert_array_equal(ds["p_friction_brake"].values,
                                  full["p_friction_brake"].values)


def test_unknown_variable_names_close_matches(veh):
    with pytest.raises(ParameterError, match="did you mean p_fc"):
        fd.simulate(veh, "ECE15", variables=["p_fcc"])


def test_friendly_names_share_the_data(full):
    assert np.shares_memory(full["speed"].values, full["body.v"].values)
    # the role variable names its source; the model variable keeps its own attributes
    assert full["speed"].attrs["source"] == "body.v"
    assert "source" not in full["body.v"].attrs


def test_chunked_outputs_equal_one_call(veh, full, monkeypatch):
    monkeypatch.setattr(results, "OUTPUT_CHUNK", 7)  # 196 times: 28 calls
    ds = fd.simulate(veh, "ECE15")
    for name in ("stack.i", "battery.v", "motor.p_elec", "hcu.mode", "driver.v_ref"):
        np.testing.assert_array_equal(ds[name].values, full[name].values)
    assert ds.sizes["time"] == full.sizes["time"] == 196


def test_no_warning_on_a_followed_cycle(full):
    assert full.attrs["warnings"] == ""
    assert full.attrs["trace_tolerance_kmh"] == 2.0
    assert full.attrs["trace_max_error_kmh"] < 2.0


def test_trace_miss_is_one_named_warning_and_an_attribute(veh):
    with pytest.warns(TraceWarning, match="missed the drive schedule") as rec:
        ds = fd.simulate(veh, "US06", variables=["speed"])
    assert len(rec) == 1
    assert ds.attrs["trace_max_error_kmh"] > 2.0
    assert ds.attrs["warnings"].startswith("TraceWarning: the vehicle missed")
    assert "\n" not in ds.attrs["warnings"]


def test_start_far_from_rest_warns_before_the_run(veh):
    cyc = fd.cycles.DriveCycle("launch", [0, 10, 20, 30], np.array([50, 50, 20, 0]) / 3.6,
                               [0, 0, 0, 0])
    with pytest.warns(CycleWarning, match="starts at 50.0 km/h"):
        with pytest.warns(TraceWarning):
            ds = fd.simulate(veh, cyc, variables=["speed"])
    assert "CycleWarning" in ds.attrs["warnings"] and "TraceWarning" in ds.attrs["warnings"]


def test_empty_battery_at_start_is_refused_before_any_solve(veh, monkeypatch):
    m = cached_model(veh, VEHICLE_OPTIONS)

    def no_solve(*a, **k):  # pragma: no cover - the point is that it is not reached
        raise AssertionError("the initial solve ran")

    monkeypatch.setattr(m, "_solve_alg", no_solve)
    with pytest.raises(ParameterError, match=r"battery.soc0.*above the empty limit"):
        fd.simulate(veh, "ECE15", params={"battery.soc0": 0.0})
    with pytest.raises(ParameterError, match=r"battery.soc_min = 0.8"):
        fd.simulate(veh, "ECE15", params={"battery.soc_min": 0.8})


def test_partial_result_keeps_the_chosen_variables(veh):
    with pytest.raises(TerminalEventError) as info:
        fd.simulate(veh, "ECE15", params={"battery.soc0": 0.0105}, variables=["p_fc"])
    part = info.value.partial
    assert "stack.p_elec" in part and "motor.tau" not in part
    assert 0 < part.sizes["time"] < 196
    # named by role like a finished run's Dataset, the role variables first
    assert list(part.data_vars)[:2] == ["speed", "speed_ref"] and "p_fc" in part
    np.testing.assert_array_equal(part["p_fc"].values, part["stack.p_elec"].values)


def test_core_variables_selection():
    from fchv_dae.core import compile_model
    from tests.core.conftest import rc_circuit

    m = compile_model(rc_circuit())
    t = np.linspace(0.0, 0.1, 11)
    full = m.simulate(t)
    ds = m.simulate(t, variables=["c.v"])
    assert [n for n in ds.data_vars if not n.startswith("event_")] == ["c.v"]
    np.testing.assert_array_equal(ds["c.v"].values, full["c.v"].values)
    with pytest.raises(ParameterError, match="unknown variable"):
        m.simulate(t, variables=["c.vv"])


def test_cli_vars_with_a_figure(tmp_path, capfd):
    import xarray as xr

    from fchv_dae import cli

    out, png = tmp_path / "r.nc", tmp_path / "r.png"
    assert cli.main(["simulate", "--cycle", "ECE15", "--vars", "stack.i", "--out", str(out),
                     "--plot", str(png)]) == 0
    assert png.read_bytes()[:4] == b"\x89PNG"
    with xr.open_dataset(out) as ds:
        assert "stack.i" in ds and "p_batt" in ds and "motor.tau" not in ds
