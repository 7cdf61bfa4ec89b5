"""Tiny studies for the study tests (fake evaluators in fakes.py)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE))

TINY = """
[study]
name = "tiny"
vehicle = "paper_fchv"
cycles = ["ECE15"]
{study_extra}
[variables]
"hcu.p_threshold" = {{ min = 2000.0, max = 10000.0 }}
"stack.n_cells" = {{ min = 80, max = 160, integer = true }}
[objective]
minimize = "h2_consumed_g"
[[constraints]]
name = "soc"
expr = "soc_final - soc_initial >= 0"
{tables}
"""
RSM = """
[design]
points = {points}
seed = 1
[optimizer]
rounds = {rounds}
"""


def tiny(tmp_path: Path, points: int = 10, rounds: int = 2, tables: str | None = None,
         study_extra: str = "", name: str = "tiny.toml") -> Path:
    path = tmp_path / name
    body = tables if tables is not None else RSM.format(points=points, rounds=rounds)
    path.write_text(TINY.format(study_extra=study_extra, tables=body))
    return path


@pytest.fixture
def tiny_study(tmp_path):
    return tiny(tmp_path)
