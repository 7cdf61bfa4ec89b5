"""The examples in the docstrings of fchv_dae.study run and are right."""

from __future__ import annotations

import doctest
import importlib

import pytest

MODULES = ["doe", "spec", "rsm", "optimise", "runner", "archive"]


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    module = importlib.import_module(f"fchv_dae.study.{name}")
    flags = doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE
    result = doctest.testmod(module, optionflags=flags, verbose=False)
    assert result.failed == 0
