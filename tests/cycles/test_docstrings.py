"""The examples in the docstrings of fchv_dae.cycles run and give what they show."""

from __future__ import annotations

import doctest
import importlib

import pytest

MODULES = [
    "fchv_dae.cycles",
    "fchv_dae.cycles.drivecycle",
    "fchv_dae.cycles.files",
    "fchv_dae.cycles.nedc",
    "fchv_dae.cycles.registry",
]


@pytest.mark.parametrize("module_name", MODULES)
def test_docstring_examples(module_name):
    module = importlib.import_module(module_name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0
    assert result.failed == 0
