"""metric_names(vehicle) is exactly what a run of it reports (the study files check
their objective and constraints against it): mutation check, docs/mutation.md; the
earlier test asked only for a subset, and dropping names or the components' own
run_metric_names passed it."""

import json

import pytest

import fchv_dae as fd
from fchv_dae.metrics import compute_metrics, metric_names


@pytest.mark.parametrize("name", ["paper_fchv", "paper_fchv_bop"])
def test_metric_names_are_what_a_run_reports(name):
    veh = fd.vehicles.get(name)
    ds = fd.simulate(veh, "ECE15")
    got = compute_metrics(ds, json.loads(ds.attrs["parameters"]), veh)
    # on top, as the docstring says: time per mode, energy terms, and the expected
    # range of a run's final SOC (expected_ranges)
    reported = {k for k in got if not k.startswith("time_in_")
                and not (k.startswith("energy_") and k.endswith("_J"))
                and not k.endswith(("_expected_min", "_expected_max"))}
    assert set(metric_names(veh)) == reported
    assert metric_names(name) == metric_names(veh)  # by its registered name too
    if name == "paper_fchv_bop":  # the stack's degradation declares its run metrics
        assert {"fc_starts", "fc_degradation_pct"} <= reported
