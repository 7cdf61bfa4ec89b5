"""The paper vehicle's exact d(hydrogen)/d(parameter) against central finite
differences (issue #31): body mass, frontal area (the drag area's), the stack's cell
count as a continuous parameter, the HCU's three thresholds and the battery's initial
SOC, on NEDC and UDDS.

The finite differences use a relative step of 1e-3: the step study (docs/sensitivity.md)
shows the plateau between 1e-3 and 1e-4, where they agree with the exact values to
1e-7..4e-5 (NEDC) and 2e-6..4e-5 (UDDS); at 1e-2 a step moves events (the initial
SOC's difference is 7 % off) and below 1e-5 the runs' own error (hydrogen converged to
~1e-7 relative) dominates. Tolerance: 1e-3 relative (the issue's), plus an absolute
floor for a derivative that is zero (P_th, never crossed on these cycles): the
difference quotient's noise, 1e-7 of the hydrogen over the step."""

import dataclasses
import warnings

import numpy as np
import pytest

import fchv_dae as fd
from fchv_dae.core import cached_model
from fchv_dae.simulation import vehicle_options

NAMES = ["body.mass", "body.area", "stack.n_cells", "hcu.ap_threshold", "hcu.v_threshold",
         "hcu.p_threshold", "battery.soc0"]
STEP = 1e-3


@pytest.fixture(scope="module")
def veh():
    v = fd.vehicles.paper_fchv()
    m = cached_model(v, vehicle_options(v))
    # the cell count as a continuous parameter for the difference quotients
    info = m.info["stack.n_cells"]
    m.info["stack.n_cells"] = dataclasses.replace(info, integer=False)
    yield v
    m.info["stack.n_cells"] = info


def _metrics(veh, cycle, params):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return fd.simulate(veh, cycle, params=params, variables=[]).attrs


# (UDDS, 10 s: the same check on the second cycle)
@pytest.mark.parametrize("cycle", ["NEDC", pytest.param("UDDS", marks=pytest.mark.slow)])
def test_hydrogen_derivatives_agree_with_central_differences(veh, cycle):
    s = fd.sensitivity(veh, cycle, NAMES)
    h2 = float(s.metric_value.sel(metric="h2_consumed_g"))
    assert h2 == pytest.approx(_metrics(veh, cycle, {})["h2_consumed_g"], rel=1e-12)
    for n in NAMES:
        v = float(s.value.sel(parameter=n))
        h = STEP * abs(v)
        up, down = _metrics(veh, cycle, {n: v + h}), _metrics(veh, cycle, {n: v - h})
        for metric in ("h2_consumed_g", "soc_final") if n == "battery.soc0" else (
                "h2_consumed_g",):
            fd_ = (up[metric] - down[metric]) / (2 * h)
            exact = float(s.derivative.sel(parameter=n, metric=metric))
            floor = 1e-7 * abs(up[metric]) / h
            assert abs(exact - fd_) <= 1e-3 * abs(exact) + floor, (n, metric, exact, fd_)
    # the heaviest mass costs hydrogen, the initial SOC saves it: signs a user expects
    d = s.derivative.sel(metric="h2_consumed_g")
    assert float(d.sel(parameter="body.mass")) > 0 > float(d.sel(parameter="battery.soc0"))
    # the other metrics come with it: the final SOC rises with the initial one (less
    # than one for one: the controller recovers part of the difference)
    assert 0 < float(s.derivative.sel(parameter="battery.soc0", metric="soc_final")) < 1


def test_the_report_and_its_files(veh, tmp_path, capsys):
    from fchv_dae.cli import main

    out, png = tmp_path / "s.nc", tmp_path / "s.png"
    assert main(["sensitivity", "--cycle", "ECE15", "--params", ",".join(NAMES), "--top", "5",
                 "--out", str(out), "--plot", str(png)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("d(h2_consumed_g)/d(parameter) on ECE15")
    assert lines[-2:] == [f"wrote {out}", f"wrote {png}"]
    s = fd.core.load_netcdf(out)
    assert list(s.parameter.values) == NAMES
    # the rows: the five largest |elasticity| of the hydrogen, largest first
    el = np.abs(s.elasticity.sel(metric="h2_consumed_g").values)
    top = [NAMES[i] for i in np.argsort(-np.nan_to_num(el, nan=-1.0), kind="stable")[:5]]
    assert [ln.split()[0] for ln in lines[2:7]] == top
    assert np.all(np.diff(el[[NAMES.index(n) for n in top]]) <= 0)
    assert png.read_bytes().startswith(b"\x89PNG")


def test_the_free_parameters_are_the_settable_ones(veh):
    from fchv_dae.core import cached_model
    from fchv_dae.simulation import vehicle_options

    m = cached_model(veh, vehicle_options(veh))
    free = fd.sensitivities.free_parameters(veh)
    assert set(NAMES) <= set(free)
    assert not [n for n in free if m.info[n].constant or n in m.derived_names]
    assert len(free) == len(m.p_names) - sum(m.info[n].constant for n in m.p_names)


def test_every_free_parameter_by_default(veh, capsys):
    from fchv_dae.cli import main

    assert main(["sensitivity", "--cycle", "ECE15"]) == 0
    lines = capsys.readouterr().out.splitlines()
    free = fd.sensitivities.free_parameters(veh)
    assert f"{len(free)} parameters" in lines[0]
    assert {ln.split()[0] for ln in lines[2:2 + len(free)]} == set(free)


def test_unknown_and_derived_parameters_are_one_line_errors(veh, capsys):
    from fchv_dae.cli import main

    assert main(["sensitivity", "--cycle", "ECE15", "--params", "body.mas"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unknown parameter(s) ['body.mas']" in err[0]
    assert main(["sensitivity", "--cycle", "ECE15", "--params", "driver.m_est"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "'driver.m_est' is computed from other parameters" in err[0]
    assert main(["sensitivity", "--cycle", "ECE15", "--params", "stack.h_P"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "'stack.h_P' is a physical constant" in err[0]


def test_the_trajectories_tangents_are_the_metrics(veh):
    # trajectories=True: d(state)/d(parameter) over time; the hydrogen state's change
    # over the run is the hydrogen metric's derivative (g = 1e3 kg)
    s = fd.sensitivity(veh, "ECE15", ["body.mass", "battery.soc0"], trajectories=True)
    d = s["d_stack.h2_mass"]
    assert d.dims == ("time", "parameter") and d.sizes["time"] == 196
    # (rtol: the metrics' central difference on the moved runs rounds to ~1e-9)
    np.testing.assert_allclose(1e3 * (d.values[-1] - d.values[0]),
                               s.derivative.sel(metric="h2_consumed_g").values, rtol=1e-7)
    assert np.all(d.values[0] == 0.0)  # (the hydrogen starts at zero whatever they are)


@pytest.mark.slow  # (25 s: the fuel-cell-system vehicle runs under IDAS, uncompiled)
def test_the_fuel_cell_system_vehicle_under_idas():
    # the replay's IDAS path (the paper vehicle runs the Rosenbrock method): body mass
    # against a central difference of 1e-3; tolerance 2e-3, the vehicle's IDAS at
    # reltol 1e-6 (its hydrogen converged to ~1e-6, the quotient's noise 1e-6 / 1e-3)
    v = fd.vehicles.get("paper_fchv_bop")
    s = fd.sensitivity(v, "ECE15", ["body.mass"])
    m0 = float(s.value.sel(parameter="body.mass"))
    h = STEP * m0
    fd_ = (_metrics(v, "ECE15", {"body.mass": m0 + h})["h2_consumed_g"]
           - _metrics(v, "ECE15", {"body.mass": m0 - h})["h2_consumed_g"]) / (2 * h)
    exact = float(s.derivative.sel(parameter="body.mass", metric="h2_consumed_g"))
    assert exact == pytest.approx(fd_, rel=2e-3)


@pytest.mark.parametrize("args, needle", [
    (["--margin", "-1"], "margin = -1.0: give the relative parameter change"),
    (["--margin", "nan"], "margin = nan"),
    (["--top", "0"], "--top 0: give the number of rows to print, at least 1"),
    (["--metric", "h2_consumd_g"], "did you mean 'h2_consumed_g'?"),
    (["--params", "body.mass,body.mass"], "'body.mass' is given twice"),
    (["--params", ","], "give one or more parameter names"),
])
def test_bad_input_is_one_line_before_any_work(args, needle, veh, capsys, monkeypatch):
    from fchv_dae import sensitivities
    from fchv_dae.cli import main

    def no_replay(*a, **k):
        raise AssertionError("the replay ran")

    monkeypatch.setattr(sensitivities, "replay", no_replay)
    argv = ["sensitivity", "--cycle", "ECE15", *(["--params", "body.mass"]
                                                 if "--params" not in args else []), *args]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0], err
