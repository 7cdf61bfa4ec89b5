"""Study declaration: parsing, round trips and validation errors."""

from __future__ import annotations

import copy
from pathlib import Path

import pytest

from fchv_dae.errors import StudyError
from fchv_dae.study.spec import KNOWN_CYCLES, Study, parse_constraint, parse_linear

ROOT = Path(__file__).resolve().parents[2]
PATHS = [
    "stack.n_cells", "hcu.ap_threshold", "hcu.v_threshold", "hcu.p_threshold",
    "hcu.soc_low", "hcu.soc_high", "battery.soc0", "vehicle.mass",
]

BASE = {
    "study": {"name": "t", "vehicle": "paper_fchv", "cycles": ["NEDC"]},
    "variables": {
        "hcu.p_threshold": {"min": 2000.0, "max": 10800.0},
        "stack.n_cells": {"min": 80, "max": 160, "integer": True},
    },
    "fixed": {"battery.soc0": 0.7},
    "objective": {"minimize": "h2_consumed_g"},
    "constraints": [{"expr": "soc_final - soc_initial >= 0"}],
    "design": {"method": "d-optimal", "model": "quadratic", "points": 8, "seed": 1},
    "optimizer": {"method": "sqp"},
}


def make(**changes) -> dict:
    """BASE with ``table__key=value`` changes (value None deletes)."""
    d = copy.deepcopy(BASE)
    for path, value in changes.items():
        *tables, key = path.split("__")
        target = d
        for t in tables:
            target = target[t]
        if value is None:
            target.pop(key)
        else:
            target[key] = value
    return d


@pytest.mark.parametrize("name", ["paper_nedc.toml", "stack_sizing_multicycle.toml"])
def test_study_files_parse_check_and_round_trip(name):
    s = Study.from_toml(ROOT / "studies" / name)
    s.check(known_paths=PATHS, known_cycles=KNOWN_CYCLES)
    assert Study.from_toml(s.to_toml_text()) == s
    assert Study.from_dict(s.to_dict()) == s
    assert s.text == (ROOT / "studies" / name).read_text()


def test_paper_study_contents():
    s = Study.from_toml(str(ROOT / "studies" / "paper_nedc.toml"))
    assert s.variable_names == [
        "hcu.ap_threshold", "hcu.v_threshold", "hcu.p_threshold", "stack.n_cells",
    ]
    assert s.n_points == 30 and s.n_terms == 15 and s.design.seed == 1
    assert s.response_metrics == ["h2_consumed_g", "soc_final", "soc_initial",
                                  "fc_nominal_power_w", "hcu_p_threshold_w"]
    m = Study.from_toml(ROOT / "studies" / "stack_sizing_multicycle.toml")
    assert m.weights == pytest.approx({"NEDC": 0.4, "UDDS": 0.3, "WLTC3b": 0.3})
    assert m.objective.expr == "h2_g_per_100km"


def test_cycle_forms_are_equivalent():
    text = """
[study]
name = "t"
vehicle = "paper_fchv"
[[study.cycle]]
name = "NEDC"
weight = 2
[[study.cycle]]
name = "UDDS"
weight = 6
[variables]
"hcu.p_threshold" = { min = 2000.0, max = 10800.0 }
[objective]
maximize = "-h2_consumed_g"
[design]
model = "linear"
"""
    s = Study.from_toml(text)
    assert s.weights == {"NEDC": 0.25, "UDDS": 0.75}
    inline = make(study__cycles=[{"name": "NEDC", "weight": 1.0}, {"name": "UDDS", "weight": 3}])
    assert Study.from_dict(inline).weights == s.weights
    assert s.n_points == 4  # default: twice the 2 linear terms
    assert Study.from_toml(s.to_toml_text()) == s


def test_expression_parsing():
    e = parse_linear("2 * (h2_consumed_g - 1) / 4 + soc_final")
    assert dict(e.coefs) == {"h2_consumed_g": 0.5, "soc_final": 1.0} and e.const == -0.5
    margin, sense, bound = parse_constraint("trace_rmse_kmh <= 2.5")
    assert sense == "<=" and bound == 2.5
    assert margin.evaluate({"trace_rmse_kmh": 2.0}) == pytest.approx(0.5)
    margin, sense, bound = parse_constraint("0.01 <= soc_final - soc_initial")
    assert margin.evaluate({"soc_final": 0.72, "soc_initial": 0.7}) == pytest.approx(0.01)


# --------------------------------------------------------------------- one test per error


def test_unknown_key_names_the_table():
    with pytest.raises(StudyError, match=r"unknown key 'pionts' in \[design\].*'points'"):
        Study.from_dict(make(design__pionts=30))
    with pytest.raises(StudyError, match=r"unknown key 'integr' in \[variables\] entry "
                                         r"'stack.n_cells'.*'integer'"):
        Study.from_dict(make(variables={"stack.n_cells": {"min": 80, "max": 160,
                                                          "integr": True}}))
    with pytest.raises(StudyError, match="unknown key 'optimiser' in the top level"):
        Study.from_dict(make(optimiser={"method": "sqp"}))
    with pytest.raises(StudyError, match=r"unknown key 'vehicles' in \[study\]"):
        Study.from_dict(make(study__vehicles="x"))


def test_unknown_parameter_path_suggests_close_matches():
    s = Study.from_dict(make(variables={"hcu.p_treshold": {"min": 2000.0, "max": 10800.0},
                                        "stack.n_cells": {"min": 80, "max": 160}}))
    with pytest.raises(StudyError, match=r"variables: unknown parameter path 'hcu.p_treshold'"
                                         r".*did you mean 'hcu.p_threshold'"):
        s.check(known_paths=PATHS, known_cycles=KNOWN_CYCLES)
    s = Study.from_dict(make(fixed={"battery.soc_0": 0.7}))
    with pytest.raises(StudyError, match=r"fixed: .*'battery.soc_0'.*'battery.soc0'"):
        s.check(known_paths=PATHS, known_cycles=KNOWN_CYCLES)


def test_min_not_below_max():
    with pytest.raises(StudyError, match=r"variables.hcu.p_threshold: min = 5000.0 is not "
                                         r"below max = 5000.0"):
        Study.from_dict(make(variables={"hcu.p_threshold": {"min": 5000.0, "max": 5000.0}}))


def test_integer_variable_with_non_integer_bounds():
    with pytest.raises(StudyError, match=r"variables.stack.n_cells: integer variable with "
                                         r"non-integer bounds.*min = 81"):
        Study.from_dict(make(variables={"stack.n_cells": {"min": 80.5, "max": 160,
                                                          "integer": True}}))


def test_objective_or_constraint_naming_no_known_metric():
    with pytest.raises(StudyError, match=r"objective.minimize: 'h2_consumed' names "
                                         r"'h2_consumed'.*did you mean 'h2_consumed_g'"):
        Study.from_dict(make(objective={"minimize": "h2_consumed"}))
    with pytest.raises(StudyError, match=r"constraints\[0\].expr: .*'soc_end'.*known metrics"):
        Study.from_dict(make(constraints=[{"expr": "soc_end - soc_initial >= 0"}]))


def test_unsafe_or_non_linear_expressions_are_rejected():
    with pytest.raises(StudyError, match="is not allowed"):
        Study.from_dict(make(objective={"minimize": "__import__('os').getcwd()"}))
    with pytest.raises(StudyError, match="multiplies two metrics"):
        Study.from_dict(make(constraints=[{"expr": "soc_final * soc_initial >= 0"}]))
    with pytest.raises(StudyError, match="use '>=' or '<='"):
        Study.from_dict(make(constraints=[{"expr": "soc_final == 0.7"}]))
    with pytest.raises(StudyError, match="cannot parse"):
        Study.from_dict(make(constraints=[{"expr": "soc_final >= "}]))


def test_too_few_design_points():
    with pytest.raises(StudyError, match=r"design.points: 5 design points are too few for the "
                                         r"6 terms of the quadratic model.*>= 6"):
        Study.from_dict(make(design__points=5))


def test_unknown_design_and_optimizer_methods():
    with pytest.raises(StudyError, match=r"design.method: unknown value 'd-optimum'.*"
                                         r"did you mean 'd-optimal'"):
        Study.from_dict(make(design__method="d-optimum"))
    with pytest.raises(StudyError, match=r"design.model: unknown value 'cubic'"):
        Study.from_dict(make(design__model="cubic"))
    with pytest.raises(StudyError, match=r"optimizer.method: unknown value 'ipopt'.*use one "
                                         r"of sqp, slsqp"):
        Study.from_dict(make(optimizer__method="ipopt"))


def test_weights_must_be_positive():
    with pytest.raises(StudyError, match=r"study.cycles: weight of 'UDDS' is 0.0; weights "
                                         r"must be > 0"):
        Study.from_dict(make(study__cycles=[{"name": "NEDC", "weight": 1.0},
                                            {"name": "UDDS", "weight": 0.0}]))
    with pytest.raises(StudyError, match="weight of 'NEDC' is -1.0"):
        Study.from_dict(make(study__cycles=[{"name": "NEDC", "weight": -1.0}]))


def test_unknown_cycle_suggests_a_name():
    s = Study.from_dict(make(study__cycles=["nedc"]))
    with pytest.raises(StudyError, match=r"unknown drive cycle 'nedc'.*did you mean 'NEDC'"):
        s.check(known_paths=PATHS, known_cycles=KNOWN_CYCLES)


def test_other_structural_errors():
    with pytest.raises(StudyError, match="TOML syntax error"):
        Study.from_toml("[study\nname = 1\n")
    with pytest.raises(StudyError, match=r"\[variables\]: missing table"):
        Study.from_dict(make(variables=None))
    with pytest.raises(StudyError, match="exactly one of minimize"):
        Study.from_dict(make(objective={"minimize": "h2_consumed_g",
                                        "maximize": "soc_final"}))
    with pytest.raises(StudyError, match="fixed.stack.n_cells: is also a design variable"):
        Study.from_dict(make(fixed={"stack.n_cells": 100}))
    with pytest.raises(StudyError, match="cycle 'NEDC' is listed twice"):
        Study.from_dict(make(study__cycles=["NEDC", "NEDC"]))
    with pytest.raises(StudyError, match="full-factorial design on this grid has 25 points"):
        Study.from_dict(make(design={"method": "full-factorial", "points": 30}))
    with pytest.raises(StudyError, match="candidate grid has only 25 distinct points"):
        Study.from_dict(make(design={"points": 26}))
    with pytest.raises(StudyError, match="design.seed: -1 is negative"):
        Study.from_dict(make(design__seed=-1))
    with pytest.raises(StudyError, match="needs at least 3 levels"):
        Study.from_dict(make(design={"model": "quadratic", "levels": 2, "points": 8}))
    with pytest.raises(StudyError, match="cannot be read"):
        Study.from_toml(ROOT / "studies" / "no_such_study.toml")


def test_default_cycle_check_uses_the_cycle_registry():
    pytest.importorskip("fchv_dae.cycles")
    Study.from_dict(make(study__cycles=["NEDC", "WLTC3b"])).check(known_paths=PATHS)
    with pytest.raises(StudyError, match=r"unknown drive cycle 'NEDX'.*known cycles: NEDC"):
        Study.from_dict(make(study__cycles=["NEDX"])).check(known_paths=PATHS)


def test_toml_text_round_trip_with_awkward_strings():
    s = Study.from_dict(make(study__description='Stack "B" — 2011\nsecond line\ttab'))
    text = s.to_toml_text()
    assert Study.from_toml(text) == s
    assert Study.from_toml(text).description == 'Stack "B" — 2011\nsecond line\ttab'
