"""Figures from Python (issue #15, items 3 and 8): ``fd.plot`` returns a Figure,
saves atomically, overlays runs, names the modes from the data, and fixes the
figure's visibility problems."""

import json

import numpy as np
import pytest
from matplotlib.figure import Figure

import fchv_dae as fd
from fchv_dae.errors import ParameterError
from fchv_dae.plot import mode_names


@pytest.fixture(scope="module")
def runs():
    veh = fd.vehicles.paper_fchv()
    return (fd.simulate(veh, "ECE15"),
            fd.simulate(veh, "ECE15", params={"stack.n_cells": 110}))


def _axis(fig, ylabel):
    (ax,) = [a for a in fig.axes if a.get_ylabel() == ylabel]
    return ax


def test_plot_returns_a_figure_and_saves_it(runs, tmp_path):
    fig = fd.plot(runs[0])
    assert isinstance(fig, Figure)
    path = tmp_path / "ece.png"
    assert isinstance(fd.plot(runs[0], path=path), Figure)
    assert path.read_bytes()[:4] == b"\x89PNG"
    assert [p.name for p in tmp_path.iterdir()] == ["ece.png"]


def test_mode_axis_is_labelled_with_the_datasets_own_names(runs):
    ds = runs[0].copy()
    ds["mode"] = ds["mode"].copy()
    # names are taken from the data, not from a table in the plotting code
    ds["mode"].attrs["flag_meanings"] = "A B C D E F"
    ax = _axis(fd.plot(ds), "mode")
    assert [t.get_text() for t in ax.get_yticklabels()] == list("ABCDEF")
    ax = _axis(fd.plot(runs[0]), "mode")
    assert [t.get_text() for t in ax.get_yticklabels()][:3] == ["Start", "Accel FCBat", "Cruise"]


def test_overlay_draws_each_run_with_its_label(runs):
    fig = fd.plot(list(runs), labels=["117 cells", "110 cells"])
    ax = _axis(fig, "SOC [-]")
    assert len(ax.get_lines()) == 2
    np.testing.assert_allclose(ax.get_lines()[1].get_ydata(), runs[1]["soc"].values)
    speed = _axis(fig, "speed [km/h]")
    texts = [t.get_text() for t in speed.get_legend().get_texts()]
    assert texts[:2] == ["117 cells", "110 cells"] and "schedule" in texts
    assert "117 cells" in fig.get_suptitle()
    with pytest.raises(ParameterError, match="one label per dataset"):
        fd.plot(list(runs), labels=["only one"])


def test_default_labels_are_the_overrides(runs):
    fig = fd.plot(list(runs))
    texts = [t.get_text() for t in _axis(fig, "speed [km/h]").get_legend().get_texts()]
    assert texts[:2] == ["defaults", "stack.n_cells=110"]
    a, b = (ds.copy() for ds in runs)
    a.attrs.update(user_parameters="{}", controller="hcu")
    b.attrs.update(user_parameters="{}", controller="ecms")
    texts = [t.get_text() for t in _axis(fd.plot([a, b]), "speed [km/h]").get_legend().get_texts()]
    assert texts[:2] == ["hcu", "ecms"]


def test_item8_figure_fixes(runs):
    ds = runs[1]
    fig = fd.plot(ds)
    speed = _axis(fig, "speed [km/h]")
    vehicle, schedule = speed.get_lines()[:2]
    assert schedule.get_zorder() > vehicle.get_zorder()  # schedule drawn on top
    assert vehicle.get_linewidth() > schedule.get_linewidth()  # and the wider one under
    demand = _axis(fig, "demand [kW]")
    assert {ln.get_label() for ln in demand.get_lines()} >= {"motor (electrical)",
                                                              "friction brakes (dissipated)"}
    sources = _axis(fig, "sources [kW]")  # FC and battery no longer share the motor's axis
    assert {ln.get_label() for ln in sources.get_lines()} >= {"FC stack",
                                                               "battery (> 0 discharging)"}
    for ax in (speed, demand, sources):  # legends outside the axes: no peak is covered
        bbox = ax.get_legend().get_bbox_to_anchor().transformed(ax.transAxes.inverted())
        assert bbox.x0 >= 1.0
    soc = _axis(fig, "SOC [-]")  # a fraction, like everything else
    assert np.nanmax(soc.get_lines()[0].get_ydata()) <= 1.0
    assert "stack.n_cells=110" in fig.get_suptitle()  # the --set override


def test_plot_after_a_netcdf_round_trip(runs, tmp_path):
    from fchv_dae.core import save_netcdf

    save_netcdf(runs[0], tmp_path / "r.nc")
    back = fd.core.load_netcdf(tmp_path / "r.nc")
    ax = _axis(fd.plot(back), "mode")
    assert [t.get_text() for t in ax.get_yticklabels()][0] == "Start"
    assert json.loads(back.attrs["user_parameters"]) == {}


def test_plot_rejects_what_is_not_a_result():
    with pytest.raises(ParameterError, match="not a simulation result"):
        fd.plot([{"speed": 1}])


def test_overlay_of_two_controllers_draws_each_on_its_own_mode_names(runs):
    # the HCU and ECMS both number their modes from 1 (1 = Start / Drive): each run
    # must be drawn at the rows of its own names, not at the other controller's
    ecms = fd.simulate(fd.vehicles.paper_fchv(controller="ecms"), "ECE15")
    ax = _axis(fd.plot([runs[0], ecms], labels=["hcu", "ecms"]), "mode")
    ticks = {t.get_text(): t.get_position()[1] for t in ax.get_yticklabels()}
    assert {"Start", "Cruise", "Pause", "Drive", "Brake", "Standstill"} <= set(ticks)
    for line, ds in zip(ax.get_lines(), (runs[0], ecms), strict=True):
        names = mode_names(ds["mode"])
        want = [ticks[names[int(v)].replace("_", " ")] for v in ds["mode"].values]
        np.testing.assert_array_equal(line.get_ydata(), want)
