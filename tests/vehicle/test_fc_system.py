"""The fuel-cell system of ``paper_fchv(fc_system="bop")`` (#25): the net efficiency
curve's shape, the operating limits every controller inherits, Pei's degradation
against a hand computation, the CLI report and the switches that turn each limit off.
"""

import warnings

import numpy as np
import pytest

import fchv_dae as fd
from fchv_dae import cli
from fchv_dae.vehicles.fchv_fc_system import efficiency_curve

_VEHICLES: dict = {}


def _bop(controller="hcu"):
    if controller not in _VEHICLES:
        _VEHICLES[controller] = fd.vehicles.paper_fchv(controller=controller, fc_system="bop")
    return _VEHICLES[controller]


def _run(controller, cycle, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # trace misses while the stack is held off
        return fd.simulate(_bop(controller), cycle, **kw)


# ------------------------------------------------------------- efficiency curve
def test_net_system_efficiency_peaks_at_part_load_and_falls_to_zero_at_idle():
    c = efficiency_curve(_bop())
    share = c["p_net"] / c["p_net_rated"]
    k = int(np.argmax(c["eta_system"]))
    # the shape: the peak between 10 % and 40 % of rated net power ...
    assert 0.10 <= share[k] <= 0.40
    # ... a published system's level: Argonne's Mirai, 63.7 % peak (Lohse-Busch et al.
    # 2018); this stack's own peak (LHV) is lower, 0.60-0.64 is the band we accept
    assert 0.55 <= c["eta_system"][k] <= 0.66
    # ... and towards zero at idle: at 1 % of rated net the plant eats most of it
    low = share > 0
    j = int(np.argmin(np.where(low, share, np.inf)))
    assert c["eta_system"][j] < 0.25
    up = c["eta_system"][low & (share <= share[k])]
    assert np.all(np.diff(up) > 0)  # rising from idle to the peak
    # the bare stack is the opposite: most efficient at the lowest load
    assert np.argmax(c["eta_stack"]) == 0
    assert np.all(c["p_aux"] > 0) and np.all(c["eta_system"] < c["eta_stack"])


# ------------------------------------------------------------- operating limits
def _events(ds, name):
    g = ds.event_guard.values.astype(str)
    return np.sort(ds.event_time.values[g == name])


def _bag1():
    """UDDS's first 505 s: FTP-75's first phase ("bag 1", 40 CFR 86.144), 17 stops in
    half the cycle's time (the slow WLTC 3b case runs a whole cycle)."""
    from fchv_dae.cycles.drivecycle import DriveCycle

    u = fd.cycles.get("UDDS")
    k = u.time <= 505.0
    return DriveCycle("UDDS-bag1", time=u.time[k], speed=u.speed[k], grade=u.grade[k],
                      source=u.source, description="FTP-75 phase 1: UDDS 0-505 s")


# (ecms_life, aecms and pmp are ECMS's variants: the rule-based, the ECMS and the
# stack-alone controllers in the default run, all six with --slow)
@pytest.mark.parametrize("controller", ["hcu", "ecms", pytest.param("ecms_life",
                                                                     marks=pytest.mark.slow),
                                        pytest.param("aecms", marks=pytest.mark.slow),
                                        pytest.param("pmp", marks=pytest.mark.slow),
                                        "fc_alone"])
# (WLTC 3b: the same limits on a second cycle, 30 s of runs; UDDS in the default run)
@pytest.mark.parametrize("cycle", ["UDDS", pytest.param("WLTC3b", marks=pytest.mark.slow)])
def test_every_controller_inherits_the_slew_limit_and_the_minimum_times(controller, cycle):
    # PMP at its default costate, without the shooting (~40-80 runs of the cycle): the
    # limits sit between any costate's request and the converter
    ds = _run(controller, _bag1() if cycle == "UDDS" else cycle,
              params={"pmp.shoot": 0.0} if controller == "pmp" else None)
    slew = 0.1 * 14985.0  # the default: 10 % of the stack's 14.985 kW per second
    # the command's rate, at the output points and between them (1 s apart)
    rate = np.abs(ds["fc_ops.p_rate"].values)
    assert rate.max() <= slew * (1 + 1e-9)
    dp = np.abs(np.diff(ds["fc_ops.p_cmd"].values)) / np.diff(ds["time"].values)
    assert dp.max() <= slew * (1 + 1e-6)
    # the converter gets the command, not the controller's request
    assert np.array_equal(ds["fc_conv.p_ref"].values, ds["fc_ops.p_cmd"].values)
    starts, stops = _events(ds, "FC start"), _events(ds, "FC stop")
    assert len(starts) == int(ds.attrs["fc_starts"]) >= 1
    tol = 1e-5  # the event location's bracket (event_tol 1e-6 s) with margin
    for t in stops:  # no stop within t_min_on of the start before it
        before = starts[starts < t]
        assert len(before) and t - before[-1] >= 20.0 - tol
    for t in starts[1:]:  # no restart within t_min_off of the stop before it
        before = stops[stops < t]
        assert len(before) and t - before[-1] >= 10.0 - tol


def test_limits_switch_off_by_parameter():
    off = {"fc_ops.t_min_on": 0.0, "fc_ops.t_min_off": 0.0, "fc_ops.m_start": 0.0,
           "fc_ops.slew_share": 1e6}
    on, free = _run("hcu", "ECE15"), _run("hcu", "ECE15", params=off)
    assert float(free["fc_ops.h2_start"].values[-1]) == 0.0
    assert float(on["fc_ops.h2_start"].values[-1]) == pytest.approx(2e-4 * on.attrs["fc_starts"])
    # without the slew limit the command follows the request's jumps within tau_cmd
    def fastest(ds):
        return (np.abs(np.diff(ds["fc_ops.p_cmd"].values)) / np.diff(ds["time"].values)).max()

    assert fastest(on) <= 1498.5 * (1 + 1e-6) < 2 * 1498.5 < fastest(free)
    assert free.attrs["fc_starts"] >= on.attrs["fc_starts"]


# ----------------------------------------------------------------- degradation
def test_degradation_is_peis_formula_on_the_runs_own_trajectory():
    """Pei, Chang & Tang (2008): loss = kp (k_load n_load + k_start n_start + k_idle
    t_idle + k_high t_high), recomputed here from the run's recorded trajectory
    (0.1 s samples of the command and the on state, the start events), not from
    the model's integrals."""
    ds = _run("hcu", "NEDC", output_step=0.1)
    t, p, on = ds["time"].values, ds["fc_ops.p_cmd"].values, ds["fc_ops.on_out"].values
    p_rated = float(ds["fc_ops.p_net_max"].values[0])  # the net rating life.p_rated binds
    kp, k_load, k_start, k_idle, k_high = 1.72, 5.93e-5, 1.96e-3, 1.26e-3, 1.47e-3
    n_start = len(_events(ds, "FC start"))
    n_load = np.abs(np.diff(p)).sum() / (0.8 * p_rated)
    dt = np.diff(t)
    mid_on = on[:-1] > 0.5
    t_idle = (dt * (mid_on & (p[:-1] < 0.1 * p_rated))).sum()
    t_high = (dt * (mid_on & (p[:-1] > 0.9 * p_rated))).sum()
    hand = kp * (k_load * n_load + k_start * n_start + k_idle * t_idle / 3600
                 + k_high * t_high / 3600)
    # tolerance: each idle/high crossing is placed to one 0.1 s sample (a start or a
    # stop is two crossings: 2 n_start 0.1 s of idle time, 2e-8 % per crossing) and the
    # sampled total variation misses reversals inside 0.1 s (the command is smooth)
    tol = kp * k_idle / 3600 * 0.1 * (2 * n_start + 10) + 1e-3 * kp * k_load * n_load
    assert ds.attrs["fc_degradation_pct"] == pytest.approx(hand, abs=tol)
    assert ds.attrs["fc_degradation_start_pct"] == pytest.approx(kp * k_start * n_start,
                                                                 rel=1e-12)
    parts = sum(ds.attrs[f"fc_degradation_{k}_pct"] for k in ("load", "start", "idle", "high"))
    assert parts == pytest.approx(ds.attrs["fc_degradation_pct"], rel=1e-12)
    # running cost: $13/kg hydrogen + $40/kW of net rating x the share of life (10 %)
    cost = 13.0 * ds.attrs["h2_consumed_g"] / 1e3 + 40.0 * p_rated / 1e3 * hand / 10.0
    assert ds.attrs["running_cost"] == pytest.approx(cost, rel=1e-3)


def test_run_metrics_are_the_declared_names():
    ds = _run("hcu", "ECE15")
    from fchv_dae.components.fuel_cell_system import StackDegradation
    from fchv_dae.metrics import metric_names

    assert set(StackDegradation.run_metric_names) <= set(ds.attrs)
    assert set(StackDegradation.run_metric_names) <= set(metric_names(_bop()))
    # a study's run keeps only what the metrics read: the same numbers
    lean = _run("hcu", "ECE15", variables=[])
    for k in StackDegradation.run_metric_names:
        assert lean.attrs[k] == ds.attrs[k]


def test_start_hydrogen_adds_to_the_fuel():
    ds = _run("hcu", "ECE15")
    stack = float(ds["stack.h2_mass"].values[-1])
    starts = float(ds["fc_ops.h2_start"].values[-1])
    assert starts > 0
    assert ds.attrs["h2_consumed_g"] == pytest.approx((stack + starts) * 1e3, rel=1e-9)


# ------------------------------------------------------------------------ CLI
def test_cli_reports_starts_degradation_and_running_cost(capsys):
    assert cli.main(["simulate", "--vehicle", "paper_fchv_bop", "--cycle", "ECE15"]) == 0
    text = capsys.readouterr().out
    for label in ("FC starts", "FC voltage loss", "by starts", "running cost"):
        assert label in text
    assert cli.main(["vehicles"]) == 0
    assert "paper_fchv_bop" in capsys.readouterr().out


def test_paper_vehicle_keeps_the_bare_stack():
    v = fd.vehicles.paper_fchv()
    names = {c.path for c in v.walk()}
    assert not {"air", "cooling", "aux", "fc_ops", "fc_life"} & names
    with pytest.raises(fd.errors.ParameterError, match="fc_system"):
        fd.vehicles.paper_fchv(fc_system="compressor")
