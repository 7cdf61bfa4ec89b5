"""Optional time series in the study archive: ``[archive] timeseries = [...]``."""

from __future__ import annotations

import numpy as np
import pytest
import xarray as xr

from fchv_dae.errors import StudyError
from fchv_dae.study import ArchiveSpec, Study, extract_series, load_archive, run_study
from fchv_dae.study.runner import evaluate_run
from fchv_dae.study.spec import KNOWN_CYCLES

#: Samples per cycle of the fake simulation (cycles differ in length).
DURATION = {"NEDC": 10.0, "UDDS": 6.0}
CALLS: list[tuple[float, str]] = []
ABORT_AFTER: list[int] = [10**9]
MARK: list[float] = [0.0]
SERIES = ["soc", "mode", "battery.v"]


def expected(x: float, cycle: str, t: np.ndarray, mark: float = 0.0) -> dict[str, np.ndarray]:
    return {
        "soc": 0.7 + 0.001 * x * t + mark,
        "mode": (np.floor(t).astype(int) % 3 + 1).astype(float),
        "battery.v": np.full(t.size, 300.0 + x + (cycle == "UDDS")),
    }


def fake_simulation(params: dict, cycle: str, vehicle: str) -> xr.Dataset:
    """A dataset like fchv_dae.simulate's: h2 = 5 + (x - 1)^2, known series over time."""
    if len(CALLS) >= ABORT_AFTER[0]:
        raise KeyboardInterrupt
    x = params.get("hcu.x", 2.5)  # (the baseline: a point off the design grid)
    CALLS.append((x, cycle))
    if x > 3.5:
        raise RuntimeError("IDAS diverged")
    t = np.arange(0.0, DURATION[cycle] + 0.5, 1.0)
    s = expected(x, cycle, t, MARK[0])
    return xr.Dataset(
        {
            "soc": ("time", s["soc"], {"units": "1", "long_name": "battery state of charge",
                                       "kind": "algebraic"}),
            "mode": ("time", s["mode"].astype(np.int32), {"long_name": "HCU operating mode"}),
            "battery.v": ("time", s["battery.v"], {"units": "V", "long_name": "terminal V"}),
            "per_event": ("event", np.zeros(2)),
        },
        coords={"time": ("time", t, {"units": "s"})},
        attrs={"h2_g_per_100km": 5.0 + (x - 1.0) ** 2, "soc_initial": 0.7,
               "soc_final": 0.7 + 0.01 * (3.0 - x), "cycle": cycle},
    )


def metrics_only(params: dict, cycle: str, vehicle: str) -> dict[str, float]:
    return dict(fake_simulation(params, cycle, vehicle).attrs)  # ("cycle": a str, dropped)


@pytest.fixture(autouse=True)
def _reset():
    CALLS.clear()
    ABORT_AFTER[0] = 10**9
    MARK[0] = 0.0
    yield


def study(archive: dict | None = None, cycles=("NEDC", "UDDS"), **design) -> Study:
    data = {
        "study": {"name": "series", "vehicle": "fake", "cycles": list(cycles)},
        "variables": {"hcu.x": {"min": 0.0, "max": 4.0}},
        "objective": {"minimize": "h2_g_per_100km"},
        "constraints": [{"expr": "soc_final - soc_initial >= 0"}],
        "design": {"model": "quadratic", "points": 5, "levels": 5} | design,
    }
    if archive is not None:
        data["archive"] = archive
    return Study.from_dict(data)


def run(s, out, **kw):
    kw.setdefault("evaluate", fake_simulation)
    return run_study(s, out, progress=False, known_paths={"hcu.x": 2.0},
                     known_cycles=KNOWN_CYCLES, **kw)


# --------------------------------------------------------------------------- study file


def test_archive_table_round_trips_and_is_optional():
    s = study({"timeseries": SERIES, "timeseries_step": 2})
    assert s.archive == ArchiveSpec(tuple(SERIES), 2.0)
    assert Study.from_toml(s.to_toml_text()) == s
    assert '[archive]\ntimeseries = ["soc", "mode", "battery.v"]' in s.to_toml_text()
    plain = study()
    assert plain.archive == ArchiveSpec() and "archive" not in plain.to_dict()
    assert "[archive]" not in plain.to_toml_text()
    assert study({}) == plain


@pytest.mark.parametrize(
    ("archive", "match"),
    [
        ({"timeseries": "soc"}, r"archive.timeseries: expected a list.*timeseries = \["),
        ({"timeseries": ["soc", 3]}, r"archive.timeseries\[1\]: 3 is not a string"),
        ({"timeseries": ["soc", ""]}, r"archive.timeseries\[1\]: empty name; remove it"),
        ({"timeseries": ["  "]}, r"archive.timeseries\[0\]: empty name"),
        ({"timeseries": ["a/b"]}, r"archive.timeseries\[0\]: 'a/b' cannot be"),
        ({"timeseries": ["soc", "soc"]}, r"'soc' is listed twice"),
        ({"timeseries": ["soc"], "timeseries_step": 0}, r"timeseries_step: must be .* > 0"),
        ({"timeseries": ["soc"], "timeseries_step": True}, r"timeseries_step: must be"),
        ({"timeseries": ["soc"], "timeseries_step": "1s"}, r"timeseries_step: must be"),
        ({"timeseries_step": 1.0}, r"timeseries_step: given .* lists no variable"),
        ({"time_series": ["soc"]}, r"unknown key 'time_series' in \[archive\]; did you mean "
                                   r"'timeseries'"),
    ],
)
def test_invalid_archive_table_is_an_error_before_anything_runs(archive, match, tmp_path):
    with pytest.raises(StudyError, match=match):
        study(archive)
    import dataclasses

    bad = dataclasses.replace(study(), archive=ArchiveSpec(timeseries="soc"))  # type: ignore
    with pytest.raises(StudyError, match="archive.timeseries: expected a list"):
        run(bad, tmp_path / "never.nc")
    assert CALLS == [] and not (tmp_path / "never.nc").exists()


# --------------------------------------------------------------------------- archive


def test_archive_holds_each_runs_series_per_cycle(tmp_path):
    out = tmp_path / "series.nc"
    run(study({"timeseries": SERIES}), out)
    with xr.open_dataset(out) as ds:
        assert ds.sizes["time_NEDC"] == 11 and ds.sizes["time_UDDS"] == 7
        assert ds["time_UDDS"].values.tolist() == list(range(7))
        assert ds["time_NEDC"].attrs["units"] == "s"
        x = ds["design"].values[:, 0]
        failed = x > 3.5
        assert failed.any() and not failed.all()
        for cycle in DURATION:
            t = ds[f"time_{cycle}"].values
            for name in SERIES:
                var = ds[f"ts_{name}@{cycle}"]
                assert var.dims == ("run", f"time_{cycle}")
                assert var.attrs["timeseries_name"] == name and var.attrs["cycle"] == cycle
                assert np.all(np.isnan(var.values[failed]))
                for r in np.flatnonzero(~failed):
                    np.testing.assert_allclose(var.values[r], expected(x[r], cycle, t)[name])
                np.testing.assert_allclose(ds[f"baseline_ts_{name}@{cycle}"].values,
                                           expected(2.5, cycle, t)[name])
                opt = float(ds["optimum"].values[0])
                np.testing.assert_allclose(ds[f"optimum_ts_{name}@{cycle}"].values,
                                           expected(opt, cycle, t)[name])
                assert ds[f"round_confirm_ts_{name}@{cycle}"].dims == ("round", f"time_{cycle}")
        soc = ds["ts_soc@NEDC"]
        assert soc.attrs["units"] == "1" and soc.attrs["long_name"] == "battery state of charge"
        assert "kind" not in soc.attrs and "units" not in ds["ts_mode@NEDC"].attrs
        assert ds["ts_battery.v@UDDS"].attrs["units"] == "V"
        assert float(ds["optimum"].values[0]) == pytest.approx(1.0, abs=1e-6)


def test_resampling_step(tmp_path):
    ds = run(study({"timeseries": ["soc", "mode"], "timeseries_step": 0.5}, cycles=["NEDC"]),
             tmp_path / "step.nc")
    t = ds["time_NEDC"].values
    assert t.tolist() == [0.5 * k for k in range(21)]
    ok = np.flatnonzero(ds["status"].values[:, 0] == "ok")
    x = ds["design"].values[ok[0], 0]
    np.testing.assert_allclose(ds["ts_soc@NEDC"].values[ok[0]], 0.7 + 0.001 * x * t)
    # an integer variable holds its previous value
    assert ds["ts_mode@NEDC"].values[ok[0], :6].tolist() == [1, 1, 2, 2, 3, 3]


def test_without_timeseries_the_archive_is_unchanged(tmp_path):
    ds = run(study(), tmp_path / "plain.nc")  # a Dataset-returning evaluator, no series
    assert not [v for v in ds.data_vars if "ts_" in str(v)]
    assert not [d for d in ds.dims if str(d).startswith("time_")]
    again = run(study(), tmp_path / "plain2.nc", evaluate=metrics_only)
    np.testing.assert_array_equal(again["metrics"].values, ds["metrics"].values)


def test_a_missing_series_fails_the_run_with_a_clear_message(tmp_path):
    out = tmp_path / "typo.nc"
    with pytest.raises(StudyError, match="every run on NEDC failed"):
        run(study({"timeseries": ["battery.vv"]}, cycles=["NEDC"]), out)
    ds = load_archive(out)
    assert set(ds["status"].values.ravel()) == {"failed"}
    msg = str(ds["message"].values[0, 0])
    assert "'battery.vv'" in msg and "did you mean 'battery.v'" in msg and "[archive]" in msg
    assert "time_NEDC" not in ds.dims

    r = evaluate_run(fake_simulation, {"hcu.x": 1.0}, "NEDC", "fake", series=("per_event",))
    assert r.status == "failed" and "not the simulation time alone" in r.message
    r = evaluate_run(metrics_only, {"hcu.x": 1.0}, "NEDC", "fake", ("soc_final",), ("soc",))
    assert r.status == "failed" and "returned only metrics" in r.message
    assert r.metrics["soc_final"] == pytest.approx(0.72)


def test_resume_keeps_the_series_of_finished_runs(tmp_path):
    out = tmp_path / "resume.nc"
    s = study({"timeseries": ["soc"]}, cycles=["NEDC"])
    ABORT_AFTER[0] = 3  # baseline + 2 design runs, then Ctrl-C
    MARK[0] = 1.0
    with pytest.raises(KeyboardInterrupt):
        run(s, out)
    first = list(CALLS)
    partial = load_archive(out)
    done = np.flatnonzero(partial["status"].values[:, 0] != "pending")
    assert done.size == 2 and partial.sizes["time_NEDC"] == 11

    CALLS.clear()
    ABORT_AFTER[0] = 10**9
    MARK[0] = 2.0
    ds = run(s, out)
    assert len(CALLS) == 5 - 2 + 1 and not set(first) & set(CALLS[:-1])  # + confirmation
    t = ds["time_NEDC"].values
    soc = ds["ts_soc@NEDC"].values
    x = ds["design"].values[:, 0]
    for r in range(5):
        if x[r] > 3.5:
            assert np.all(np.isnan(soc[r]))
            continue
        mark = 1.0 if r in done else 2.0  # computed before the interruption, not again
        np.testing.assert_allclose(soc[r], 0.7 + 0.001 * x[r] * t + mark)
    np.testing.assert_allclose(ds["baseline_ts_soc@NEDC"].values, 0.7 + 0.0025 * t + 1.0)

    CALLS.clear()
    again = run(s, out)
    assert CALLS == []
    np.testing.assert_array_equal(again["ts_soc@NEDC"].values, soc)
    np.testing.assert_array_equal(again["optimum_ts_soc@NEDC"].values,
                                  ds["optimum_ts_soc@NEDC"].values)


def test_series_travel_back_from_process_pools_and_dask(tmp_path):
    s = study({"timeseries": SERIES})
    serial = run(s, tmp_path / "serial.nc")
    pool = run(s, tmp_path / "pool.nc", workers=2)
    for name in SERIES:
        var = f"ts_{name}@UDDS"
        np.testing.assert_array_equal(pool[var].values, serial[var].values)
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None
    ) as cluster, distributed.Client(cluster) as client:
        dask = run(s, tmp_path / "dask.nc", client=client)
    assert dask.attrs["backend"] == "dask"
    np.testing.assert_array_equal(dask["ts_soc@NEDC"].values, serial["ts_soc@NEDC"].values)


def test_extract_series_from_the_real_simulator():
    """Smoke test (~1.5 s): the friendly names and model paths exist in simulate()'s result."""
    from fchv_dae.study import simulate_dataset

    names = ("speed", "soc", "h2_mass", "p_fc", "mode", "battery.v")
    rec = evaluate_run(simulate_dataset, {}, "ECE15", "paper_fchv", ("h2_consumed_g",),
                       names, 5.0)
    assert rec.status == "ok", rec.message
    assert rec.time[0] == 0.0 and rec.time[-1] == 195.0 and rec.time.size == 40
    assert set(rec.series) == set(names)
    assert rec.series_attrs["soc"] == {"units": "1", "long_name": "battery state of charge"}
    assert rec.series_attrs["speed"]["units"] == "m/s"
    assert np.isfinite(rec.series["p_fc"]).all() and rec.series["h2_mass"][-1] > 0
    t, values, _ = extract_series(simulate_dataset({}, "ECE15", "paper_fchv"), ["soc"])
    assert t.size == 196 and values["soc"][0] == pytest.approx(rec.series["soc"][0])


def test_summary_mentions_the_series(tmp_path):
    from fchv_dae.study import summary_text

    ds = run(study({"timeseries": ["soc", "battery.v"]}), tmp_path / "s.nc")
    assert ("Time series per run: battery.v, soc (NEDC 11 samples, UDDS 7 samples; "
            "ds['ts_<name>@<cycle>'])") in summary_text(ds)
