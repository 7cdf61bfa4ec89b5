"""The DP optimum on the paper's vehicle: replay, grid convergence, outputs, bad input."""

import json

import numpy as np
import pytest
import xarray as xr

import fchv_dae as fd
from fchv_dae.cli import main
from fchv_dae.cycles import DriveCycle
from fchv_dae.errors import (
    GridError,
    InfeasibleCycleError,
    ParameterError,
    UnreachableTargetError,
)
from fchv_dae.optimal import replay, save

#: coarse settings for the tests that check behaviour, not accuracy
FAST = {"soc_step": 1e-3, "p_step": 500.0}


@pytest.fixture(scope="module")
def veh():
    return fd.vehicles.paper_fchv()


@pytest.fixture(scope="module")
def ece_dp(veh):
    return fd.optimal(veh, "ECE15")


def _step_means(ds, dt=1.0):
    """Mean stack power of each dt step of the simulator's output (trapezoid)."""
    t, p = ds.time.values, ds["p_fc"].values
    edges = np.arange(t[0], t[-1] + 1e-9, dt)
    cum = np.concatenate([[0.0], np.cumsum(np.diff(t) * (p[1:] + p[:-1]) / 2)])
    return np.diff(np.interp(edges, t, cum)) / np.diff(edges)


@pytest.mark.parametrize("params", [None, {"stack.n_cells": 100, "body.mass": 900}])
def test_replay_reproduces_the_simulators_hydrogen(veh, params):
    """The simulator's own stack power through the quasi-static model gives its
    hydrogen within 0.5 % and its final SOC within 0.001, at default and at
    changed parameters (a change reaches both models)."""
    cyc = fd.cycles.get("ECE15")
    ds = fd.simulate(veh, cyc, params=params, output_step=0.05)
    r = replay(veh, cyc, _step_means(ds), params=params)
    assert r["h2_g"] == pytest.approx(ds.attrs["h2_consumed_g"], rel=5e-3)
    assert r["soc"][-1] == pytest.approx(ds.attrs["soc_final"], abs=1e-3)


def test_parameter_change_reaches_the_dp(veh, ece_dp):
    ds = fd.optimal(veh, "ECE15", params={"stack.n_cells": 100, "body.mass": 900}, **FAST)
    assert ds.attrs["p_fc_max_w"] == pytest.approx(ece_dp.attrs["p_fc_max_w"] * 100 / 117)
    vals = json.loads(ds.attrs["parameters"])
    assert vals["body.mass"] == 900 and vals["driver.m_est"] == pytest.approx(911.1111111)
    # a heavier car on the same trace needs more hydrogen
    assert ds.attrs["h2_corrected_g"] > ece_dp.attrs["h2_corrected_g"] * 1.1


def test_dp_is_charge_sustaining_and_beats_the_hcu(veh, ece_dp):
    a = ece_dp.attrs
    assert a["soc_final"] >= a["soc_target"] - 1e-9 and a["soc_final"] < a["soc_target"] + 1e-3
    sim = fd.simulate(veh, fd.cycles.get("ECE15")).attrs
    # the HCU's hydrogen corrected to the initial SOC with the DP's value of charge
    hcu = sim["h2_consumed_g"] - a["h2_value_of_soc_g"] * (sim["soc_final"] - sim["soc_initial"])
    assert a["h2_consumed_g"] < hcu
    # the cumulative hydrogen is the sum of the stages, the SOC path starts at soc0
    assert float(ece_dp["h2_mass"][-1]) * 1e3 == pytest.approx(a["h2_consumed_g"])  # kg
    assert float(ece_dp["soc"][0]) == pytest.approx(0.7)
    # the bus balance closes at every step: FC + battery converter = motor
    np.testing.assert_allclose(ece_dp["p_motor"] - ece_dp["p_batt_bus"],
                               0.95 * ece_dp["p_fc"], atol=1e-6)


def test_grid_convergence(veh, ece_dp):
    """Halving the SOC and power steps changes the hydrogen by < 0.1 %."""
    fine = fd.optimal(veh, "ECE15", soc_step=2.5e-4, p_step=25.0)
    assert fine.attrs["h2_corrected_g"] == pytest.approx(ece_dp.attrs["h2_corrected_g"],
                                                         rel=1e-3)


def test_netcdf_output(veh, tmp_path):
    ds = fd.optimal(veh, "ECE15", **FAST)
    out = tmp_path / "dp.nc"
    save(ds, out)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dp.nc"]
    back = xr.open_dataset(out)
    for name in ("soc", "h2_mass", "p_fc", "p_batt", "p_motor"):
        assert back[name].attrs["units"] and back[name].attrs["long_name"]
    assert back.attrs["Conventions"].startswith("CF")
    for key in ("h2_consumed_g", "h2_corrected_g", "soc_final", "soc_step", "p_step_w",
                "dt_s", "parameters"):
        assert key in back.attrs
    back.close()


def test_unreachable_final_soc_names_the_reachable_range(veh):
    short = DriveCycle("short", np.array([0.0, 10.0, 20.0]), np.array([0.0, 5.0, 0.0]),
                       np.zeros(3))
    with pytest.raises(UnreachableTargetError, match=r"reachable final SOC is \[0\.6\d+, "
                                                     r"0\.7[0-4]\d+\]"):
        fd.optimal(veh, short, soc_final=0.8, **FAST)


def test_cycle_the_powertrain_cannot_follow(veh):
    with pytest.raises(InfeasibleCycleError, match=r"at t = .* s .*more than its envelope"):
        fd.optimal(veh, "ECE15", params={"motor.t_peak": 30.0}, **FAST)


def test_cycle_beyond_the_sources_power(veh):
    """1.2 m/s^2 at 100 km/h: within the motor's 35 kW envelope, beyond what the
    stack at full power plus the battery's discharge capability can deliver."""
    steep = DriveCycle("steep", np.array([0.0, 40.0, 41.0, 50.0]),
                       np.array([0.0, 100.0, 104.32, 104.32]) / 3.6, np.zeros(4))
    with pytest.raises(InfeasibleCycleError, match=r"steep cannot be followed from SOC 0\.700: "
                                                   r"at t = 40 s the motor asks 3\d\.\d kW of "
                                                   r"the bus, .* can give 2\d\.\d kW"):
        fd.optimal(veh, steep, **FAST)


@pytest.mark.parametrize("kw, match", [
    ({"soc_step": 0.01}, "soc_step = 0.01 is too coarse"),
    ({"p_step": 5000.0}, "p_step = 5000 W is too coarse"),
    ({"soc_step": -1.0}, "soc_step = -1.0 must be a positive"),
    ({"soc_bounds": (0.75, 0.9)}, "initial SOC = 0.7000 lies outside"),
    ({"soc_bounds": (0.0, 1.2)}, "must lie inside the battery's range"),
    ({"dt": 0.0}, "dt = 0.0 must be a positive"),
])
def test_bad_grid_settings(veh, kw, match):
    with pytest.raises(GridError, match=match):
        fd.optimal(veh, "ECE15", **{**FAST, **kw})


def test_bad_parameter_is_the_simulators_error(veh):
    with pytest.raises(ParameterError, match="unknown parameter"):
        fd.optimal(veh, "ECE15", params={"stack.ncells": 100}, **FAST)


def test_cli_optimal(tmp_path, capsys):
    out = tmp_path / "dp.nc"
    assert main(["optimal", "--cycle", "ECE15", "--out", str(out), "--soc-step", "0.001",
                 "--p-step", "500", "--set", "body.mass=800"]) == 0
    text = capsys.readouterr().out
    assert "hydrogen consumed" in text and "wrote" in text
    with xr.open_dataset(out) as ds:
        assert json.loads(ds.attrs["user_parameters"]) == {"body.mass": 800.0}
    assert main(["optimal", "--cycle", "ECE15", "--soc-step", "0.05"]) == 2
    assert "GridError" in capsys.readouterr().err


def test_charge_capability_limits_the_regeneration(monkeypatch, ece_dp):
    """With a charge cut-off voltage v_max the battery never takes more than
    v_max (v_max - E)/R; the rest of the braking goes to the friction brakes."""
    from fchv_dae.components.battery import Battery
    from fchv_dae.core import Parameter

    class limited(Battery):  # noqa: N801 - the battery with an unbounded v_max
        v_max = Parameter(240.0, "V", "charge cut-off voltage (test)")

    import importlib

    monkeypatch.setattr(importlib.import_module("fchv_dae.vehicles.fchv"), "Battery", limited)
    veh = fd.vehicles.paper_fchv()
    ds = fd.optimal(veh, "ECE15", params={"battery.v_max": 211.0})
    assert ds.attrs["charge_limit"] == 1
    from fchv_dae.vehicles.fchv_optimum import _resolve
    from fchv_dae.vehicles.fchv_quasi_static import QuasiStaticFCHV

    _, _, values = _resolve(veh, "ECE15", {"battery.v_max": 211.0})
    _, e, _, p_chg = QuasiStaticFCHV(veh, values).battery_state(ds["soc"].values[:-1])
    np.testing.assert_allclose(p_chg, np.maximum(211.0 * (211.0 - e) / values["battery.R"], 0))
    assert np.all(-ds["p_batt"].values <= p_chg + 1e-6)
    assert np.any(-ds["p_batt"].values > p_chg - 1.0)  # the limit binds somewhere
    assert ds.attrs["h2_corrected_g"] > ece_dp.attrs["h2_corrected_g"]


def test_cli_optimal_checks_out_first_and_takes_the_common_options(tmp_path, capsys,
                                                                   monkeypatch):
    # a missing folder is a one-line OutputError before the DP runs, not a
    # FileNotFoundError traceback after it; -q/-v go after the command as for the others
    import importlib

    dp_package = importlib.import_module("fchv_dae.optimal")  # fd.optimal is the function

    def no_dp(*a, **k):
        raise AssertionError("the DP ran before --out was checked")

    monkeypatch.setattr(dp_package, "optimal", no_dp)
    assert main(["optimal", "--cycle", "ECE15", "--out", str(tmp_path / "no" / "dp.nc")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "OutputError" in err and "does not exist" in err
    csv = tmp_path / "c.csv"
    csv.write_text("time,speed\n0,0\n10,5\n20,0\n")
    with pytest.raises(AssertionError, match="before --out"):  # parsed: reached the DP
        main(["optimal", "-q", "--cycle", str(csv), "--speed-unit", "km/h"])


def test_corrected_hydrogen_is_to_the_initial_soc_for_any_target(veh):
    # h2_corrected_g means equal battery energy at start and end (the simulator's
    # metric, the strategies' comparison); with soc_final = 0.72 the DP charges the
    # battery 0.02, and its corrected hydrogen must come back near the 0.70 optimum
    # (within the change of the marginal value over 0.02 SOC), not stay at the raw value
    base = fd.optimal(veh, "ECE15", **FAST)
    up = fd.optimal(veh, "ECE15", soc_final=0.72, **FAST)
    assert up.attrs["h2_consumed_g"] > 1.4 * base.attrs["h2_consumed_g"]
    assert up.attrs["h2_corrected_g"] == pytest.approx(base.attrs["h2_corrected_g"], rel=0.05)


def test_the_optimum_holds_in_the_full_simulator():
    # the DP's optimal stack power, replayed as a table in the forward-facing DAE
    # (PrescribedPower): the simulator's hydrogen at the DP's final SOC (valued with
    # the DP's own marginal value of charge) within 0.5 % of the DP's, the same
    # tolerance as the reverse replay; measured ECE15 +0.13 %, NEDC +0.07 %
    import warnings

    from fchv_dae.optimal import simulate_optimum

    dp = fd.optimal(fd.vehicles.paper_fchv(), "ECE15")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ds = simulate_optimum(dp)
    a, d = ds.attrs, dp.attrs
    at_dp_soc = a["h2_consumed_g"] + d["h2_value_of_soc_g"] * (d["soc_final"] - a["soc_final"])
    assert at_dp_soc == pytest.approx(d["h2_consumed_g"], rel=5e-3)
    assert abs(a["soc_final"] - d["soc_final"]) < 2e-3
    assert a["trace_max_error_kmh"] < 0.5
    assert ds["mode"].attrs["flag_meanings"] == "Drive Brake Standstill"


def test_the_optimum_holds_at_the_powertrains_limit():
    """Issue #26: US06 from its stop at 135 s to 360 s at 80 % speed, which the DP
    solves with the battery at its discharge limit on the long climb to 93 km/h.
    The prescribed-power controller asked the stack only the table's step-mean power
    with a DC-link limit that assumed the stack at full power, so the forward model
    drove the battery past its fold (the integrator failed at t = 164.7 s); now the
    stack is raised to the battery's discharge limit where needed. Measured: DP
    21.155 g, simulator 21.086 g at SOC 0.6983 (DP 0.7000): at the DP's SOC within
    0.5 % as on ECE15."""
    import warnings

    from fchv_dae.cycles.drivecycle import DriveCycle
    from fchv_dae.optimal import simulate_optimum

    us06 = fd.cycles.get("US06")
    k = (us06.time >= 135) & (us06.time <= 360)
    cyc = DriveCycle(name="US06-limit", time=us06.time[k] - 135, speed=0.8 * us06.speed[k],
                     grade=us06.grade[k], source="US06 135-360 s at 80 % speed",
                     description="a climb at the powertrain's limit")
    dp = fd.optimal(fd.vehicles.paper_fchv(), cyc)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ds = simulate_optimum(dp, cycle=cyc)
    a, d = ds.attrs, dp.attrs
    at_dp_soc = a["h2_consumed_g"] + d["h2_value_of_soc_g"] * (d["soc_final"] - a["soc_final"])
    assert at_dp_soc == pytest.approx(d["h2_consumed_g"], rel=5e-3)
    assert a["trace_max_error_kmh"] < 0.5


def test_a_coarse_pass_without_a_path_widens_the_window(veh, monkeypatch):
    """The coarse pass (every 4th power) may find no path on a cycle at the
    powertrain's limit that the fine controls can follow (US06 at 85 % speed with the
    grid up to a full battery: 69.23 g over the whole SOC range; before, a bare
    ValueError 'no feasible control at stage 0'). Simulated here by a coarse rollout
    that fails: the fine pass then takes
    the battery's whole range and finds the same optimum; when no path exists at all
    the error is typed and names the grid."""
    import importlib

    problem = importlib.import_module("fchv_dae.vehicles.fchv_optimum")
    ref = fd.optimal(veh, "ECE15", **FAST)
    real = problem.rollout
    calls = []

    def coarse_fails(res, x0, trans):
        calls.append(res.grid.size)
        if len(calls) == 1:
            raise ValueError("no feasible control at stage 0")
        return real(res, x0, trans)

    monkeypatch.setattr(problem, "rollout", coarse_fails)
    ds = fd.optimal(veh, "ECE15", **FAST)
    # the whole range the strategies may use: battery.soc_min to the charge limit soc_high
    assert ds.attrs["soc_grid_min"] == pytest.approx(0.01)
    assert ds.attrs["soc_grid_max"] == pytest.approx(0.8)
    assert ds.attrs["h2_consumed_g"] == pytest.approx(ref.attrs["h2_consumed_g"], rel=1e-6)

    def never(res, x0, trans):
        raise ValueError("no feasible control at stage 3")

    monkeypatch.setattr(problem, "rollout", never)
    with pytest.raises(InfeasibleCycleError, match=r"at the powertrain's limit.*finer grid"):
        fd.optimal(veh, "ECE15", **FAST)


def test_the_optimum_keeps_the_strategies_charge_limit(veh):
    """Issue #26: no strategy charges above SOC_up (the controller interface's
    soc_high), so neither does the DP (it charged WLTC 3b's battery to 0.89 where
    the strategies stop at 0.8). Lowered to 0.7005 on ECE15, the optimum reaches the
    limit and stays below it; that the window then stops widening is the regression
    test of the loop that never ended once a limit of 0.8 was built as
    0.7999999999999999."""
    free = fd.optimal(veh, "ECE15")
    assert float(free["soc"].max()) > 0.7008
    capped = fd.optimal(veh, "ECE15", params={"hcu.soc_high": 0.7005})
    assert float(capped["soc"].max()) <= 0.7005 + 1e-9
    assert capped.attrs["soc_grid_max"] == pytest.approx(0.7005)
    assert capped.attrs["h2_consumed_g"] >= free.attrs["h2_consumed_g"]


def test_an_off_grid_target_is_met_exactly(veh):
    """Issue #26: the SOC grid holds the target, so an optimum to a target between the
    initial SOC's grid nodes ends at it, and its hydrogen lies between the optima to
    the neighbouring nodes (before: ECE15 to 0.70004 ended up to 3 steps above, 2.396 g
    against 2.365 g to 0.7 and 2.397 g to 0.7005)."""
    lo = fd.optimal(veh, "ECE15", soc_final=0.7)
    mid = fd.optimal(veh, "ECE15", soc_final=0.70004)
    hi = fd.optimal(veh, "ECE15", soc_final=0.7005)
    assert mid.attrs["soc_final"] == pytest.approx(0.70004, abs=1e-5)
    h = [d.attrs["h2_consumed_g"] for d in (lo, mid, hi)]
    assert h[0] < h[1] < h[2]
    # linear between the neighbours to the curvature of the cost-to-go: within 10 % of
    # the neighbours' difference
    assert h[1] == pytest.approx(h[0] + 0.08 * (h[2] - h[0]), abs=0.1 * (h[2] - h[0]))


def test_the_dp_on_a_grade(veh):
    """Issue #32: the DP on a graded cycle. ECE15 at +2 % needs 139.8 kJ more at the
    wheels: the optimum rises by that work valued at the flat optimum's marginal
    hydrogen per joule of battery energy, within [0.7, 1.5] of it (measured +1.87 g
    uphill, -1.72 g downhill); the replay of the simulator's own graded run gives its
    hydrogen within 0.5 % and its final SOC within 0.001, as on flat cycles."""
    base = fd.cycles.get("ECE15")

    def graded(g):
        return DriveCycle(name=f"ECE15 at {g:+.0%}", time=base.time, speed=base.speed,
                          grade=np.full(base.time.shape, g), source="test", description="")

    h = {g: fd.optimal(veh, graded(g), **FAST).attrs["h2_consumed_g"] for g in (0.02, 0, -0.02)}
    work = 700.0 * 9.81 * np.sin(np.arctan(0.02)) * base.distance_km * 1e3
    flat = fd.optimal(veh, base, **FAST).attrs
    per_j = flat["h2_value_of_soc_g"] / (6.825 * 3600 * 210.0)  # g per J of battery energy
    assert 0.7 * work * per_j < h[0.02] - h[0] < 1.5 * work * per_j
    assert 0.7 * work * per_j < h[0] - h[-0.02] < 1.5 * work * per_j
    sim = fd.simulate(veh, graded(0.02), output_step=0.05)
    rep = replay(veh, graded(0.02), _step_means(sim))
    assert rep["h2_g"] == pytest.approx(sim.attrs["h2_consumed_g"], rel=5e-3)
    assert rep["soc"][-1] == pytest.approx(sim.attrs["soc_final"], abs=1e-3)


@pytest.mark.parametrize("dt", [0.5, 2.0])
def test_the_dp_at_other_time_steps(veh, ece_dp, dt):
    """Issue #32: only dt = 1 s was tested (a stage cost without the step length
    halved the optimum at dt = 2 unseen). At 0.5 s and 2 s the optimum is the 1 s one
    within its time-discretisation error: measured +0.13 % (0.5 s) and -0.20 % (2 s;
    the 2-point Gauss means of a 2 s step smooth ECE15's 1 s kinks). Tolerance 1 %."""
    ds = fd.optimal(veh, "ECE15", dt=dt)
    assert ds.attrs["dt_s"] == dt
    assert ds.sizes["step"] == int(np.ceil(195 / dt))
    assert ds.attrs["h2_consumed_g"] == pytest.approx(ece_dp.attrs["h2_consumed_g"], rel=0.01)
    assert ds.attrs["distance_km"] == pytest.approx(ece_dp.attrs["distance_km"], rel=1e-3)
    assert ds.attrs["soc_final"] >= ds.attrs["soc_target"] - 1e-9
