"""Studies: declared in TOML, run by a kind, archived as one tidy netCDF Dataset.

Kinds: ``rsm`` (the paper's D-optimal design + quadratic response surfaces + SQP, in
sequential rounds; Xuan, Kim & Kim 2011), ``sweep`` and ``direct``; see
:mod:`fchv_dae.study.kinds`. The archive layout is described in
:mod:`fchv_dae.study.store`.

>>> from fchv_dae.study import Study, run_study, load, summary_text   # doctest: +SKIP
>>> ds = run_study(Study.from_toml("studies/paper_nedc.toml"), "paper.nc")  # doctest: +SKIP
>>> print(summary_text(load("paper.nc")))                              # doctest: +SKIP
"""

from fchv_dae.study.kinds import run_study
from fchv_dae.study.report import plot_study, summary_text
from fchv_dae.study.spec import KNOWN_METRICS, Study
from fchv_dae.study.store import load

__all__ = ["KNOWN_METRICS", "Study", "load", "plot_study", "run_study", "summary_text"]
