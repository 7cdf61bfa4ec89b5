"""A study's warnings name the run they come from (issue #29 item 7): with several
workers, runs' warnings reached the terminal with nothing to tell them apart."""

import warnings

import pytest

from fchv_dae.study.execute import evaluate_one, run_label


def _warns(params, cycle, vehicle, controller):
    warnings.warn("the stack ran above its maximum", UserWarning, stacklevel=1)
    return {"h2_consumed_g": 1.0}


def _warns_then_fails(params, cycle, vehicle, controller):
    warnings.warn("about to fail", RuntimeWarning, stacklevel=1)
    raise ValueError("no")


def test_a_warning_names_its_run():
    with pytest.warns(UserWarning) as rec:
        status, _, metrics, _ = evaluate_one(_warns, {"hcu.p_threshold": 8000.0,
                                                      "stack.n_cells": 117.0},
                                             "UDDS", "paper_fchv", None)
    assert status == "ok" and metrics == {"h2_consumed_g": 1.0}
    (w,) = rec.list
    assert str(w.message) == ("run UDDS hcu.p_threshold=8000, stack.n_cells=117: "
                              "the stack ran above its maximum")


def test_a_failed_run_keeps_its_warnings_named():
    with pytest.warns(RuntimeWarning, match=r"^run NEDC \(defaults\): about to fail$"):
        status, message, _, _ = evaluate_one(_warns_then_fails, {}, "NEDC", "paper_fchv",
                                             None)
    assert status == "failed" and message == "ValueError: no"


def test_run_label_formats_numbers_and_text():
    assert run_label({"b": 0.1 + 0.2, "a": "x"}, "ECE15") == "run ECE15 a=x, b=0.3"
