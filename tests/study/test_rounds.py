"""Sequential response surfaces (optimizer.rounds / shrink), baseline and best-run reporting.

The evaluator is exactly quadratic for x <= 2.5 and has a cubic term beyond, so the
quadratic of round 0 (over x in [0, 4]) is biased, while a round-1 trust region of half
the box around a point with x <= 1.5 lies where the quadratic is exact: its optimum must be
the true constrained optimum to solver precision.
"""

from __future__ import annotations

import numpy as np
import pytest

from fchv_dae.errors import StudyError
from fchv_dae.study import Study, load_archive, plot_study, run_study, summary_text
from fchv_dae.study.runner import trust_region
from fchv_dae.study.spec import KNOWN_CYCLES

DEFAULTS = {"hcu.x": 3.0, "stack.n": 5, "battery.soc0": 0.7}
#: the constrained optimum: x = 1, n = 3 (the SOC constraint n <= 3 is active)
OPT_X, OPT_N, OPT_H2 = 1.0, 3.0, 10.0 + 0.5 * (3 - 4) ** 2
CALLS: list[tuple] = []
ABORT_AFTER: list[int] = [10**9]


def kinked(params: dict, cycle: str, vehicle: str) -> dict[str, float]:
    """10 + (x-1)^2 + (n-4)^2/2 + 20 max(0, x-2.5)^3, SOC recovers for n <= 3."""
    p = DEFAULTS | params
    x, n = float(p["hcu.x"]), float(p["stack.n"])
    h2 = 10.0 + (x - 1.0) ** 2 + 0.5 * (n - 4.0) ** 2 + 20.0 * max(0.0, x - 2.5) ** 3
    return {"h2_consumed_g": h2, "soc_initial": p["battery.soc0"],
            "soc_final": p["battery.soc0"] + 0.01 * (3.0 - n)}


def kinked_failing(params: dict, cycle: str, vehicle: str) -> dict[str, float]:
    """:func:`kinked`, but the 'solver' fails at x = 0.5 (a level of round 1 only)."""
    if abs(params["hcu.x"] - 0.5) < 1e-12:
        raise RuntimeError("IDAS convergence failure at x = 0.5")
    return kinked(params, cycle, vehicle)


def counting(params: dict, cycle: str, vehicle: str) -> dict[str, float]:
    if len(CALLS) >= ABORT_AFTER[0]:
        raise KeyboardInterrupt
    CALLS.append((tuple(sorted(params.items())), cycle))
    return kinked(params, cycle, vehicle)


@pytest.fixture(autouse=True)
def _reset():
    CALLS.clear()
    ABORT_AFTER[0] = 10**9
    yield


def study(rounds: int = 2, **optimizer) -> Study:
    return Study.from_dict({
        "study": {"name": "kinked", "vehicle": "fake", "cycles": ["NEDC"]},
        "variables": {"hcu.x": {"min": 0.0, "max": 4.0},
                      "stack.n": {"min": 1, "max": 5, "integer": True}},
        "fixed": {"battery.soc0": 0.7},
        "objective": {"minimize": "h2_consumed_g"},
        "constraints": [{"expr": "soc_final - soc_initial >= 0"}],
        "design": {"model": "quadratic", "points": 12, "seed": 2},
        "optimizer": {"rounds": rounds} | optimizer,
    })


def run(s, out, **kw):
    kw.setdefault("evaluate", kinked)
    return run_study(s, out, progress=False, known_paths=DEFAULTS, known_cycles=KNOWN_CYCLES,
                     **kw)


def measured_best(ds, upto_round: int) -> np.ndarray:
    """Best feasible point among the runs and confirmations of rounds <= upto_round."""
    rows = np.flatnonzero(ds["run_round"].values <= upto_round)
    pts = [ds["design"].values[r] for r in rows]
    h2 = [ds["metrics"].sel(metric="h2_consumed_g").values[r, 0] for r in rows]
    ok = [ds["constraint_measured"].values[r, 0, 0] >= 0 for r in rows]
    for r in range(upto_round + 1):
        pts.append(ds["round_optimum"].values[r])
        h2.append(float(ds["round_objective_confirmed"].values[r]))
        ok.append(bool(ds["round_constraint_confirmed"].values[r, 0, 0] >= 0))
    h2 = np.where(ok, h2, np.inf)
    return np.asarray(pts[int(np.argmin(h2))])


def test_second_round_in_a_trust_region_finds_the_exact_constrained_optimum(tmp_path):
    ds = run(study(), tmp_path / "rounds.nc")
    assert ds.sizes["round"] == 2 and ds.attrs["stage"] == "complete"
    # round 0: the cubic beyond x = 2 biases the whole-box quadratic
    x0 = float(ds["round_optimum"].values[0, 0])
    assert abs(x0 - OPT_X) > 0.05
    assert float(ds["round_fit_r2"].sel(response="h2_consumed_g@NEDC").values[0]) < 0.999
    # round 1: centred on the best feasible point so far, half the box, moved inside it
    centre = ds["round_centre"].values[1]
    np.testing.assert_array_equal(centre, measured_best(ds, 0))
    lo, hi = trust_region(study(), centre, 0.5)
    np.testing.assert_array_equal(ds["round_min"].values[1], lo)
    np.testing.assert_array_equal(ds["round_max"].values[1], hi)
    assert hi[0] <= 2.5  # the region is where the evaluator is exactly quadratic ...
    r2 = ds["round_fit_r2"].sel(response="h2_consumed_g@NEDC").values[1]
    assert r2 == pytest.approx(1.0, abs=1e-12)  # ... so the fit is exact
    rows = ds["run_round"].values == 1
    inside = np.all((ds["design"].values >= lo) & (ds["design"].values <= hi), axis=1)
    assert int(ds["round_fit_n"].values[1, 0]) == int(inside.sum()) >= 12
    assert rows.sum() <= 12  # points simulated before are not repeated
    # exact surfaces: SQP reaches the optimum to its tolerance; the confirmed objective is
    # 10.5 + (x - 1)^2, so 1e-6 in x is 1e-12 in the objective
    assert float(ds["round_optimum"].values[1, 0]) == pytest.approx(OPT_X, abs=1e-6)
    assert float(ds["round_optimum"].values[1, 1]) == OPT_N
    assert float(ds["round_objective_confirmed"].values[1]) == pytest.approx(OPT_H2, abs=1e-10)
    assert float(ds["round_constraint_confirmed"].values[1, 0, 0]) == 0.0  # 0.01 * (3 - 3)
    # the reported optimum is the better confirmed round
    assert ds.attrs["selected_round"] == 1
    np.testing.assert_allclose(ds["optimum"].values, [OPT_X, OPT_N], atol=1e-6)
    assert float(ds["objective_confirmed"]) == pytest.approx(OPT_H2, abs=1e-10)
    assert np.allclose(ds["coef"].values, ds["round_coef"].values[1])
    # the baseline: the vehicle defaults (x = 3, n = 5) with the fixed SOC
    assert float(ds["objective_baseline"]) == pytest.approx(10 + 4 + 0.5 + 20 * 0.5**3, abs=1e-12)
    assert float(ds["constraint_baseline"][0, 0]) == pytest.approx(-0.02, abs=1e-12)
    text = summary_text(ds)
    for piece in ("2 round(s) done of 2", "reported: round 1", "round 1: 12 design points",
                  "better than the baseline (the baseline violates 1 constraint(s))"):
        assert piece in text
    assert plot_study(ds, tmp_path / "rounds.png").stat().st_size > 10_000


def test_one_round_reports_a_design_run_better_than_the_confirmed_optimum(tmp_path):
    ds = run(study(rounds=1), tmp_path / "one.nc")
    assert "round" in ds.dims and ds.sizes["round"] == 1
    best = int(ds["best_run"])
    h2 = ds["objective_measured"].values
    feasible = ds["constraint_measured"].values[:, 0, 0] >= 0
    assert best == int(np.flatnonzero(feasible)[np.argmin(h2[feasible])])
    conf = float(ds["objective_confirmed"])
    if h2[best] < conf:  # the biased surface missed the best run: said so
        assert f"NOTE: design run {best} (round 0) meets every constraint" in summary_text(ds)
    else:  # pragma: no cover - depends on the design, checked below
        pytest.fail("expected the biased round-0 optimum to be worse than a design run")


def test_failed_runs_of_a_later_round_are_recorded_and_the_study_goes_on(tmp_path):
    ds = run(study(), tmp_path / "fail.nc", evaluate=kinked_failing)
    status = ds["status"].values[:, 0]
    failed = np.flatnonzero(status == "failed")
    assert failed.size > 0
    assert set(failed) == set(np.flatnonzero(np.isclose(ds["design"].values[:, 0], 0.5)))
    assert set(ds["run_round"].values[failed]) == {1}
    for r in failed:
        assert ds["message"].values[r, 0] == "RuntimeError: IDAS convergence failure at x = 0.5"
    inside = np.all((ds["design"].values >= ds["round_min"].values[1])
                    & (ds["design"].values <= ds["round_max"].values[1]), axis=1)
    assert int(ds["round_fit_n"].values[1, 0]) == int(inside.sum()) - failed.size
    assert float(ds["objective_confirmed"]) == pytest.approx(OPT_H2, abs=1e-10)
    assert f"{failed.size} failed" in summary_text(ds)


def test_resume_in_the_second_round_redoes_nothing(tmp_path):
    out = tmp_path / "resume.nc"
    reference = run(study(), tmp_path / "reference.nc")
    n_round0 = int(np.sum(reference["run_round"].values == 0))
    ABORT_AFTER[0] = 1 + n_round0 + 1 + 3  # baseline, round 0 and its confirmation, 3 more
    with pytest.raises(KeyboardInterrupt):
        run(study(), out, evaluate=counting)
    partial = load_archive(out)
    assert partial.sizes["round"] == 2 and int((partial["status"] == "ok").sum()) == \
        n_round0 + 3
    first = set(CALLS)
    CALLS.clear()
    ABORT_AFTER[0] = 10**9
    ds = run(study(), out, evaluate=counting)
    assert not (first & set(CALLS))
    n_total = ds.sizes["run"]
    assert len(CALLS) == (n_total - n_round0 - 3) + 1  # the rest of round 1 + confirmation
    for name in ("design", "round_min", "round_max", "round_optimum", "optimum"):
        np.testing.assert_array_equal(ds[name].values, reference[name].values)
    CALLS.clear()
    run(study(), out, evaluate=counting)
    assert CALLS == []


def test_trust_region_moves_inside_the_box_and_keeps_integer_levels():
    s = study()
    lo, hi = trust_region(s, np.array([3.9, 5.0]), 0.5)
    assert lo.tolist() == [2.0, 3.0] and hi.tolist() == [4.0, 5.0]
    lo, hi = trust_region(s, np.array([0.2, 1.0]), 0.25)  # n: 1 wide -> 3 levels
    assert lo.tolist() == [0.0, 1.0] and hi.tolist() == [1.0, 3.0]
    lo, hi = trust_region(s, np.array([2.0, 3.0]), 0.125)
    assert lo.tolist() == [1.75, 2.0] and hi.tolist() == [2.25, 4.0]


def test_rounds_and_shrink_are_validated_and_round_trip():
    assert study(rounds=3, shrink=0.4).optimizer.shrink == 0.4
    s = study(rounds=3, shrink=0.4)
    assert Study.from_toml(s.to_toml_text()) == s
    assert "rounds" not in study(rounds=1).to_dict()["optimizer"]  # old archives resume
    with pytest.raises(StudyError, match="optimizer.rounds: must be an integer >= 1"):
        study(rounds=0)
    with pytest.raises(StudyError, match="optimizer.shrink: must be a number between 0 and 1"):
        study(shrink=1.0)
    with pytest.raises(StudyError, match="unknown key 'round' in \\[optimizer\\]"):
        Study.from_dict(study().to_dict() | {"optimizer": {"round": 2}})
