"""The ``direct`` study with exact gradients (issue #31): the same optimum as with
finite differences, in fewer runs. Two thresholds on ECE15, from a corner of the box."""

import pytest

from fchv_dae.study import Study, run_study

TOML = """
[study]
name = "direct-{g}"
vehicle = "paper_fchv"
kind = "direct"
cycles = ["ECE15"]
baseline = false

[variables]
"hcu.ap_threshold" = {{ min = 0.15, max = 0.45 }}
"hcu.v_threshold" = {{ min = 3.0, max = 10.0 }}

[fixed]
"battery.soc0" = 0.7

[objective]
minimize = "h2_consumed_g"

[[constraints]]
name = "soc-recovery"
expr = "soc_final - soc_initial >= -0.02"

[optimizer]
maxiter = 6
ftol = 1e-7
gradient = "{g}"
start = {{ "hcu.ap_threshold" = 0.4, "hcu.v_threshold" = 9.0 }}
"""


def _run(tmp_path, g):
    (tmp_path / f"{g}.toml").write_text(TOML.format(g=g))
    ds = run_study(Study.from_toml(tmp_path / f"{g}.toml"), tmp_path / f"{g}.nc")
    return ds, ds.sizes["eval"]


def test_exact_gradients_reach_the_differences_optimum_in_fewer_runs(tmp_path):
    exact, n_exact = _run(tmp_path, "exact")
    finite, n_finite = _run(tmp_path, "finite")
    # one run per iterate and the confirmation, against three per iterate
    assert n_exact < n_finite
    best = [float(d["confirmed"].values[-1]) for d in (exact, finite)]
    assert best[0] == pytest.approx(best[1], rel=1e-3), best
    assert best[0] < float(exact["confirmed"].values[0])  # it went downhill
    # the gradient runs carry their derivatives (d__<metric>__<variable index>)
    names = [str(v) for v in exact.data_vars]
    assert any("d__h2_consumed_g__1" in n for n in names), names[:20]
