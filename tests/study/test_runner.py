"""run_study on analytic evaluators: end to end, failures, resume, pools and Dask."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from fchv_dae.errors import StudyError
from fchv_dae.study import Study, load_archive, plot_study, run_study, summary_text
from fchv_dae.study.archive import write_archive
from fchv_dae.study.spec import KNOWN_CYCLES

#: Parameter paths and defaults of the fake vehicle.
DEFAULTS = {"hcu.x": 2.0, "hcu.y": 2.0, "stack.n": 4, "battery.soc0": 0.7, "vehicle.mass": 1.0}
OPT_H2 = 10.0 + 0.25 + 0.25 + 0.5 * 0.3**2  # at x = 0.5, y = 1.5, n = 3

CALLS: list[tuple[tuple, str]] = []
ABORT_AFTER: list[int] = [10**9]
MARK: list[float] = [0.0]


def analytic(params: dict, cycle: str, vehicle: str) -> dict[str, float]:
    """Exactly quadratic: min 10 + (x-1)^2 + (y-2)^2 + (n-3.3)^2/2 s.t. x + y <= 2."""
    p = DEFAULTS | params
    x, y, n = p["hcu.x"], p["hcu.y"], p["stack.n"]
    h2 = 10.0 + (x - 1.0) ** 2 + (y - 2.0) ** 2 + 0.5 * (n - 3.3) ** 2
    soc0 = p["battery.soc0"]
    return {
        "h2_consumed_g": h2,
        "h2_g_per_100km": h2 / 0.11,
        "distance_km": 11.0,
        "soc_initial": soc0,
        "soc_final": soc0 + 0.05 * (2.0 - x - y),
        "n_events": MARK[0],
    }


def failing_corner(params: dict, cycle: str, vehicle: str) -> dict[str, float]:
    """Like :func:`analytic` but the solver 'diverges' where x + y >= 7."""
    if params.get("hcu.x", 0) + params.get("hcu.y", 0) >= 7:
        raise RuntimeError(f"IDAS diverged at x={params['hcu.x']}, y={params['hcu.y']}")
    return analytic(params, cycle, vehicle)


def counting(params: dict, cycle: str, vehicle: str) -> dict[str, float]:
    if len(CALLS) >= ABORT_AFTER[0]:
        raise KeyboardInterrupt
    CALLS.append((tuple(sorted(params.items())), cycle))
    return analytic(params, cycle, vehicle)


def two_cycles(params: dict, cycle: str, vehicle: str) -> dict[str, float]:
    """h2 = (x-1)^2 on NEDC, (x-3)^2 on UDDS; SOC recovers for x <= 2.8 / 2.2."""
    x = params.get("hcu.x", 2.0)
    centre, limit = {"NEDC": (1.0, 2.8), "UDDS": (3.0, 2.2)}[cycle]
    return {
        "h2_g_per_100km": 5.0 + (x - centre) ** 2,
        "soc_initial": 0.7,
        "soc_final": 0.7 + 0.01 * (limit - x),
    }


@pytest.fixture(autouse=True)
def _reset_counters():
    CALLS.clear()
    ABORT_AFTER[0] = 10**9
    MARK[0] = 0.0
    yield


def study3(**design) -> Study:
    return Study.from_dict(
        {
            "study": {"name": "analytic", "vehicle": "fake", "cycles": ["NEDC"]},
            "variables": {
                "hcu.x": {"min": 0.0, "max": 4.0},
                "hcu.y": {"min": 0.0, "max": 4.0},
                "stack.n": {"min": 1, "max": 5, "integer": True},
            },
            "fixed": {"battery.soc0": 0.7},
            "objective": {"minimize": "h2_consumed_g"},
            "constraints": [{"expr": "soc_final - soc_initial >= 0", "name": "soc"}],
            "design": {"method": "d-optimal", "model": "quadratic", "points": 14, "seed": 3}
            | design,
        }
    )


def run(study, out, **kw):
    kw.setdefault("evaluate", analytic)
    return run_study(study, out, progress=False, known_paths=DEFAULTS,
                     known_cycles=KNOWN_CYCLES, **kw)


def test_end_to_end_finds_and_confirms_the_known_optimum(tmp_path):
    out = tmp_path / "study.nc"
    ds = run(study3(), out)
    assert ds.attrs["stage"] == "complete"
    assert np.allclose(ds["optimum"].values, [0.5, 1.5, 3.0], atol=1e-5)
    assert ds["optimum"].sel(variable="stack.n").item() == 3.0
    assert float(ds["objective_predicted"]) == pytest.approx(OPT_H2, abs=1e-8)
    assert float(ds["objective_confirmed"]) == pytest.approx(OPT_H2, abs=1e-8)
    assert np.allclose(ds["optimum_predicted"], ds["optimum_confirmed"], atol=1e-8)
    assert np.allclose(ds["fit_r2"], 1.0)
    assert float(ds["constraint_confirmed"][0, 0]) == pytest.approx(0.0, abs=1e-7)
    assert float(ds["objective_baseline"]) == pytest.approx(10 + 1 + 0.5 * 0.7**2)
    assert set(ds["status"].values.ravel()) == {"ok"}
    # the design: integer values, in range, all distinct
    n = ds["design"].sel(variable="stack.n").values
    assert np.all(n == np.round(n)) and set(n) <= {1, 2, 3, 4, 5}
    assert len(np.unique(ds["design"].values, axis=0)) == 14

    # plain xarray reads it; attributes are netCDF-safe and hold the provenance
    with xr.open_dataset(out) as plain:
        assert plain.sizes["run"] == 14 and plain.sizes["term"] == 10
        assert plain.attrs["study_json"] == study3().to_json()
        assert Study.from_toml(plain.attrs["study_text"]) == study3()
        assert json.loads(plain.attrs["optimizer_json"])["feasible"] is True
        assert plain.attrs["started"] <= plain.attrs["finished"]
        for value in plain.attrs.values():
            assert isinstance(value, str | int | float | np.number)

    text = summary_text(load_archive(out))
    for piece in ("Study 'analytic'", "14 points", "14 ok, 0 failed", "h2_consumed_g@NEDC",
                  "Optimum (SQP", "stack.n", "confirmed", "baseline"):
        assert piece in text
    png = plot_study(load_archive(out), tmp_path / "study.png")
    assert png.stat().st_size > 10_000


def test_failed_runs_are_recorded_and_the_study_goes_on(tmp_path):
    out = tmp_path / "fail.nc"
    ds = run(study3(), out, evaluate=failing_corner, workers=2)
    status = ds["status"].values[:, 0]
    failed = np.flatnonzero(status == "failed")
    x, y = ds["design"].values[:, 0], ds["design"].values[:, 1]
    assert failed.size > 0 and set(failed) == set(np.flatnonzero(x + y >= 7))
    for r in failed:
        assert ds["message"].values[r, 0].startswith("RuntimeError: IDAS diverged")
        assert np.all(np.isnan(ds["metrics"].values[r, 0]))
    assert int(ds["fit_n"].values[0]) == 14 - failed.size
    assert np.allclose(ds["optimum"].values, [0.5, 1.5, 3.0], atol=1e-5)
    assert ds.attrs["backend"] == "process-pool"
    assert f"{failed.size} failed" in summary_text(ds)

    CALLS.clear()
    again = run(study3(), out, evaluate=counting)  # failed runs are finished runs
    assert CALLS == [] and int((again["status"] == "failed").sum()) == failed.size
    fixed = run(study3(), out, evaluate=counting, retry_failed=True)
    assert set(fixed["status"].values.ravel()) == {"ok"}
    redone = [c for c in CALLS if dict(c[0])["hcu.x"] + dict(c[0])["hcu.y"] >= 7]
    assert len(redone) == failed.size  # (plus a confirmation: the fits changed)


def test_resume_after_interruption_never_redoes_a_finished_run(tmp_path):
    out = tmp_path / "resume.nc"
    study = study3()
    ABORT_AFTER[0] = 6  # baseline + 5 design runs, then Ctrl-C
    MARK[0] = 1.0
    with pytest.raises(KeyboardInterrupt):
        run(study, out, evaluate=counting)
    first = set(CALLS)
    partial = load_archive(out)
    assert partial.attrs["stage"] == "running"
    assert int((partial["status"] == "ok").sum()) == 5
    assert str(partial["baseline_status"].values[0]) == "ok"
    assert "5 ok, 0 failed, 9 pending" in summary_text(partial)

    CALLS.clear()
    ABORT_AFTER[0] = 10**9
    MARK[0] = 2.0
    ds = run(study, out, evaluate=counting)
    second = set(CALLS)
    assert len(CALLS) == (14 - 5) + 1  # remaining design runs + confirmation, no baseline
    assert not (first & second)
    design_params = {
        tuple(sorted(({"battery.soc0": 0.7} | p).items()))
        for p in ({"hcu.x": r[0], "hcu.y": r[1], "stack.n": int(r[2])}
                  for r in ds["design"].values)
    }
    assert design_params <= {c[0] for c in first | second}
    marks = ds["metrics"].sel(metric="n_events").values[:, 0]
    assert int(np.sum(marks == 1.0)) == 5 and int(np.sum(marks == 2.0)) == 9
    assert ds.attrs["stage"] == "complete"
    assert np.allclose(ds["optimum"].values, [0.5, 1.5, 3.0], atol=1e-5)

    CALLS.clear()
    again = run(study, out, evaluate=counting)
    assert CALLS == []  # everything, confirmation included, was finished
    assert float(again["objective_confirmed"]) == pytest.approx(OPT_H2, abs=1e-8)
    assert again.attrs["created"] == partial.attrs["created"]


def test_changed_study_needs_restart(tmp_path):
    out = tmp_path / "changed.nc"
    run(study3(), out)
    with pytest.raises(StudyError, match=r"different study definition \(\[design\] changed\)"
                                         r".*restart=True"):
        run(study3(seed=4), out)
    CALLS.clear()
    ds = run(study3(seed=4), out, evaluate=counting, restart=True)
    assert len(CALLS) == 14 + 2  # baseline + design + confirmation, all redone
    assert json.loads(ds.attrs["study_json"])["design"]["seed"] == 4
    out.write_bytes(b"not a netCDF file")
    with pytest.raises(StudyError, match="cannot be read as netCDF.*restart=True"):
        run(study3(seed=4), out)
    assert run(study3(seed=4), out, restart=True).attrs["stage"] == "complete"


def test_validation_happens_before_any_run(tmp_path):
    study = Study.from_dict(study3().to_dict() | {"fixed": {"battery.soc_0": 0.7}})
    with pytest.raises(StudyError, match="did you mean 'battery.soc0'"):
        run(study, tmp_path / "never.nc", evaluate=counting)
    assert CALLS == [] and not (tmp_path / "never.nc").exists()


def test_multicycle_weighted_objective_and_per_cycle_constraints(tmp_path):
    study = Study.from_dict(
        {
            "study": {
                "name": "two-cycles", "vehicle": "fake", "baseline": False,
                "cycles": [{"name": "NEDC", "weight": 1.0}, {"name": "UDDS", "weight": 3.0}],
            },
            "variables": {"hcu.x": {"min": 0.0, "max": 4.0}},
            "objective": {"minimize": "h2_g_per_100km"},
            "constraints": [{"expr": "soc_final - soc_initial >= 0"}],
            "design": {"model": "quadratic", "points": 5, "levels": 9},
        }
    )
    ds = run(study, tmp_path / "multi.nc", evaluate=two_cycles)
    # unconstrained weighted optimum 2.5; the UDDS constraint caps x at 2.2
    assert float(ds["optimum"].values[0]) == pytest.approx(2.2, abs=1e-6)
    margins = ds["constraint_confirmed"].sel(constraint=0)
    assert float(margins.sel(cycle="UDDS")) == pytest.approx(0.0, abs=1e-8)
    assert float(margins.sel(cycle="NEDC")) == pytest.approx(0.006, abs=1e-8)
    expected = 5 + 0.25 * 1.2**2 + 0.75 * 0.8**2
    assert float(ds["objective_confirmed"]) == pytest.approx(expected, abs=1e-8)
    assert list(ds["response"].values) == [
        "h2_g_per_100km@NEDC", "h2_g_per_100km@UDDS", "soc_final@NEDC", "soc_final@UDDS",
        "soc_initial@NEDC", "soc_initial@UDDS",
    ]
    assert "baseline_metrics" not in ds
    assert ds["cycle_weight"].values.tolist() == [0.25, 0.75]


def test_process_pool_needs_a_picklable_evaluator(tmp_path):
    with pytest.raises(StudyError, match="cannot be pickled.*module-level function"):
        run(study3(), tmp_path / "x.nc", workers=2, evaluate=lambda p, c, v: {})


def test_too_many_failures_are_archived_then_reported(tmp_path):
    out = tmp_path / "bad.nc"
    with pytest.raises(StudyError, match="usable runs for the 10 model terms"):
        run(study3(), out, evaluate=failing_everywhere)
    ds = load_archive(out)
    assert ds.attrs["stage"] == "fit-failed" and "usable runs" in ds.attrs["fit_error"]
    assert "Fit failed" in summary_text(ds)


def failing_everywhere(params: dict, cycle: str, vehicle: str) -> dict[str, float]:
    if params.get("hcu.x", 0) > 1:
        raise ValueError("bad point")
    return analytic(params, cycle, vehicle)


def test_dask_local_cluster(tmp_path):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None
    ) as cluster, distributed.Client(cluster) as client:
        ds = run(study3(), tmp_path / "dask.nc", client=client)
        assert ds.attrs["backend"] == "dask"
        assert np.allclose(ds["optimum"].values, [0.5, 1.5, 3.0], atol=1e-5)
        ds2 = run(study3(), tmp_path / "dask2.nc", scheduler=cluster.scheduler_address)
        assert np.array_equal(ds2["metrics"].values, ds["metrics"].values, equal_nan=True)


def test_failed_write_leaves_the_previous_archive_intact(tmp_path, monkeypatch):
    out = tmp_path / "atomic.nc"
    run(study3(), out)
    before = out.read_bytes()

    def broken_to_netcdf(self, target, *args, **kwargs):
        Path(target).write_bytes(b"half a netCDF file")
        raise OSError("No space left on device")

    monkeypatch.setattr(xr.Dataset, "to_netcdf", broken_to_netcdf)
    with pytest.raises(OSError, match="No space left"):
        write_archive(xr.Dataset({"x": ("i", [1.0])}), out)
    with pytest.raises(OSError, match="No space left"):
        run(study3(), out, restart=True)
    monkeypatch.undo()
    assert out.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["atomic.nc"]  # no temp files left
    assert load_archive(out).attrs["stage"] == "complete"

    import fchv_dae.files as files

    def broken_fsync(path):
        raise OSError("I/O error")

    monkeypatch.setattr(files, "_fsync_file", broken_fsync)
    with pytest.raises(OSError, match="I/O error"):
        write_archive(xr.Dataset({"x": ("i", [1.0])}), out)
    assert out.read_bytes() == before


def test_default_evaluator_is_picklable_and_the_simulator_is_imported_lazily():
    import pickle
    import subprocess
    import sys

    from fchv_dae.study.runner import simulate_metrics

    assert pickle.loads(pickle.dumps(simulate_metrics)) is simulate_metrics
    code = (  # what importing fchv_dae.study adds to what importing fchv_dae loads
        "import sys, fchv_dae; before = set(sys.modules); import fchv_dae.study; "
        "print(sorted(m for m in set(sys.modules) - before if m.startswith(("
        "'fchv_dae.vehicles', 'fchv_dae.simulation', 'fchv_dae.core', 'casadi', "
        "'matplotlib', 'distributed', 'tqdm'))))"
    )
    root = Path(__file__).resolve().parents[2]
    out = subprocess.run([sys.executable, "-c", code], cwd=root, capture_output=True,
                         text=True, check=True)
    assert out.stdout.strip() == "[]"
