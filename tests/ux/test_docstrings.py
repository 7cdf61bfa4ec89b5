"""The docstring examples of the modules added for issue #15 run as shown."""

import doctest
import importlib

import pytest


@pytest.mark.parametrize("name", ["fchv_dae.log", "fchv_dae.paramdoc", "fchv_dae.cli.output",
                                  "fchv_dae.plot"])
def test_docstring_examples(name, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0 and result.failed == 0
