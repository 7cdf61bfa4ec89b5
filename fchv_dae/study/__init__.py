"""Optimisation studies: D-optimal design of experiments, response surfaces and SQP.

Reproduces the method of Xuan, Kim & Kim (J. Mech. Sci. Tech. 2011): choose design
points (D-optimal from a level grid), simulate each on the drive cycles, fit quadratic
response surfaces of hydrogen use and battery state of charge, and minimise the fitted
hydrogen use subject to SOC recovery by SQP; then confirm the optimum by simulation.

Examples
--------
>>> from fchv_dae.study import Study, run_study, load_archive, summary_text
>>> study = Study.from_toml("studies/paper_nedc.toml")        # doctest: +SKIP
>>> ds = run_study(study, "paper_nedc.nc", workers=2)          # doctest: +SKIP
>>> print(summary_text(load_archive("paper_nedc.nc")))         # doctest: +SKIP
"""

from fchv_dae.study.archive import load_archive, plot_study, summary_text, write_archive
from fchv_dae.study.doe import (
    Design,
    PolynomialModel,
    candidate_grid,
    d_optimal_indices,
    generate_design,
    latin_hypercube,
    log_det_information,
    n_terms,
    to_coded,
    to_natural,
    variable_levels,
)
from fchv_dae.study.optimise import (
    OptimumResult,
    SurfaceProblem,
    combine_surfaces,
    optimise_surfaces,
    sqp_minimize,
)
from fchv_dae.study.rsm import ResponseFit, fit_response
from fchv_dae.study.runner import (
    evaluate_run,
    extract_series,
    run_study,
    simulate_dataset,
    simulate_metrics,
)
from fchv_dae.study.spec import (
    KNOWN_METRICS,
    ArchiveSpec,
    Constraint,
    CycleSpec,
    DesignSpec,
    Objective,
    OptimizerSpec,
    Study,
    Variable,
    parse_constraint,
    parse_linear,
)

__all__ = [
    "KNOWN_METRICS",
    "ArchiveSpec",
    "Constraint",
    "CycleSpec",
    "Design",
    "DesignSpec",
    "Objective",
    "OptimizerSpec",
    "OptimumResult",
    "PolynomialModel",
    "ResponseFit",
    "Study",
    "SurfaceProblem",
    "Variable",
    "candidate_grid",
    "combine_surfaces",
    "d_optimal_indices",
    "evaluate_run",
    "extract_series",
    "fit_response",
    "generate_design",
    "latin_hypercube",
    "load_archive",
    "log_det_information",
    "n_terms",
    "optimise_surfaces",
    "parse_constraint",
    "parse_linear",
    "plot_study",
    "run_study",
    "simulate_dataset",
    "simulate_metrics",
    "sqp_minimize",
    "summary_text",
    "to_coded",
    "to_natural",
    "variable_levels",
    "write_archive",
]
