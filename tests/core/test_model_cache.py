"""The disk cache of compiled models (fchv_dae.core.solver.cache)."""

import importlib

import numpy as np
import pytest

from fchv_dae.core import SolverOptions, compile_model
from fchv_dae.core.solver import cache as model_cache

from .conftest import hysteresis_circuit, rc_circuit


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("FCHV_DAE_CACHE", str(tmp_path))
    return tmp_path


def _no_flatten(monkeypatch):
    def fail(system):
        raise AssertionError("flatten() called: the model was not loaded from the cache")

    monkeypatch.setattr(importlib.import_module("fchv_dae.core.flatten"), "flatten", fail)


def test_second_compile_loads_and_gives_identical_results(cache, monkeypatch):
    t = np.linspace(0, 1, 101)
    ref = compile_model(hysteresis_circuit()).simulate(t)
    assert len(list(cache.glob("*.pkl"))) == 1
    _no_flatten(monkeypatch)
    m = compile_model(hysteresis_circuit())  # a new, equal system
    ds = m.simulate(t)
    # the same compiled functions: the same numbers to the last bit, events included
    np.testing.assert_array_equal(ds["c.v"].values, ref["c.v"].values)
    np.testing.assert_array_equal(ds["event_time"].values, ref["event_time"].values)
    assert ds.attrs["n_events"] == ref.attrs["n_events"] > 0


def test_a_loaded_model_simulates_without_unpickling_its_equations(cache, monkeypatch):
    # the flat model's sympy equations (0.2-0.3 s to unpickle for the paper vehicle)
    # are read only when asked for; a simulation reads none of them
    from fchv_dae.core.flatten import FlatSystem

    t = np.linspace(0, 1, 101)
    ref = compile_model(hysteresis_circuit()).simulate(t)
    loaded = []
    monkeypatch.setattr(FlatSystem, "__setstate__",
                        lambda self, state: (loaded.append(1), self.__dict__.update(state)),
                        raising=False)
    m = compile_model(hysteresis_circuit())
    ds = m.simulate(t, params={"c.C": 2e-3})  # a parameter set: names, bounds read
    assert loaded == []
    np.testing.assert_array_equal(m.simulate(t)["c.v"].values, ref["c.v"].values)
    assert ds.attrs["model"] == ref.attrs["model"]
    assert len(m.flat.equations) > 0 and loaded == [1]  # on demand, once
    assert m.flat is m.flat and loaded == [1]


def test_other_values_or_options_miss(cache, monkeypatch):
    compile_model(rc_circuit(R=100.0))
    compile_model(rc_circuit(R=200.0))  # another parameter value: another model
    compile_model(rc_circuit(R=100.0), SolverOptions(reltol=1e-8))
    assert len(list(cache.glob("*.pkl"))) == 3
    _no_flatten(monkeypatch)
    m = compile_model(rc_circuit(R=200.0))
    assert m.flat.parameters["r.R"] == 200.0


def test_unreadable_entry_is_rebuilt(cache):
    compile_model(rc_circuit())
    (entry,) = cache.glob("*.pkl")
    entry.write_bytes(b"not a pickle")
    m = compile_model(rc_circuit())
    ds = m.simulate(np.linspace(0, 0.5, 11))
    # RC charging: v = V (1 - exp(-t/RC)), RC = 0.1 s
    np.testing.assert_allclose(ds["c.v"].values, 10 * (1 - np.exp(-ds.time.values / 0.1)),
                               atol=1e-6)
    assert entry.read_bytes() != b"not a pickle"


def test_disabled(tmp_path, monkeypatch):
    monkeypatch.setenv("FCHV_DAE_CACHE", "off")
    assert model_cache.cache_dir() is None
    compile_model(rc_circuit())
    assert not list(tmp_path.iterdir())


def test_unpicklable_system_is_not_cached(cache):
    s = rc_circuit()
    object.__setattr__(s, "callback", lambda: None)  # a lambda cannot be pickled
    assert model_cache.model_key(s, SolverOptions()) is None
    compile_model(s)
    assert not list(cache.glob("*.pkl"))


def test_old_entries_are_pruned(cache, monkeypatch):
    monkeypatch.delenv("FCHV_DAE_CACHE_KEEP", raising=False)  # (the suite keeps all)
    monkeypatch.setattr(model_cache, "KEEP", 2)
    for r in (100.0, 200.0, 300.0):
        compile_model(rc_circuit(R=r))
    assert len(list(cache.glob("*.pkl"))) == 2
    _no_flatten(monkeypatch)
    compile_model(rc_circuit(R=300.0))  # the newest is kept


def test_the_least_recently_used_entry_goes_first(cache, monkeypatch):
    # a model loaded by every run stayed the oldest written and was removed first
    import os
    import time

    monkeypatch.delenv("FCHV_DAE_CACHE_KEEP", raising=False)
    monkeypatch.setattr(model_cache, "KEEP", 2)
    a, b = rc_circuit(R=100.0), rc_circuit(R=200.0)
    compile_model(a)
    compile_model(b)
    old = time.time() - 60  # both written a minute ago, a before b
    for k, s in enumerate((a, b)):
        path = cache / f"{model_cache.model_key(s, SolverOptions())}.pkl"
        os.utime(path, (old + k, old + k))
    compile_model(rc_circuit(R=100.0))  # loaded now: used last
    compile_model(rc_circuit(R=300.0))  # a third entry: one of the first two goes
    _no_flatten(monkeypatch)
    compile_model(rc_circuit(R=100.0))  # still there (b was removed)
    monkeypatch.setenv("FCHV_DAE_CACHE_KEEP", "5")
    assert model_cache.keep() == 5
    monkeypatch.setenv("FCHV_DAE_CACHE_KEEP", "many")
    assert model_cache.keep() == model_cache.KEEP  # not a number: the default


def _cell_module(name, code, filename=None):
    """A module as a notebook cell or ``python -c`` makes it: no ``__file__``; with
    ``filename`` its source is in linecache (what IPython does for cells)."""
    import linecache
    import sys
    import types

    mod = types.ModuleType(name)
    if filename:
        linecache.cache[filename] = (len(code), None, code.splitlines(True), filename)
    exec(compile(code, filename or "<string>", "exec"), mod.__dict__)
    sys.modules[name] = mod
    return mod


CELL = """
import sympy as sp
from fchv_dae.components.electrical import OnePort
from fchv_dae.core import Parameter

class MyResistor(OnePort):
    R = Parameter(100.0, "ohm", "resistance")

    def equations(self):
        return super().equations() + [sp.Eq(self.v, {k} * self.R * self.i)]
"""


def test_a_class_without_a_module_file_is_keyed_by_its_source_or_not_cached(monkeypatch):
    from fchv_dae.components.electrical import Capacitor, ConstantVoltage, Ground
    from fchv_dae.core import System

    def circuit(mod):
        s = System("rc", src=ConstantVoltage(V=10.0), r=mod.MyResistor(),
                   c=Capacitor(C=1e-3), gnd=Ground())
        s.connect(s.src.p, s.r.p)
        s.connect(s.r.n, s.c.p)
        s.connect(s.c.n, s.src.n, s.gnd.p)
        return s

    monkeypatch.delitem(__import__("sys").modules, "fchv_cell", raising=False)
    keys = [model_cache.model_key(circuit(_cell_module("fchv_cell", CELL.format(k=k),
                                                       f"<cell-{k}>")), SolverOptions())
            for k in (1, 2)]
    # an edited cell is another model, or (Python < 3.13: inspect finds no class
    # source without a module file) not cached at all; never the old model
    assert keys[0] is None or keys[0] != keys[1]
    bare = _cell_module("fchv_cell", CELL.format(k=1))  # python -c: no source to key on
    assert model_cache.model_key(circuit(bare), SolverOptions()) is None


def test_a_script_read_from_stdin_is_not_cached_and_runs(tmp_path):
    # `python - < script.py`: the module's __file__ is '<stdin>', no file to hash
    # (was: FileNotFoundError '<stdin>' in the key); the model is built, not cached
    import os
    import subprocess
    import sys
    from pathlib import Path

    script = CELL.format(k=1) + """
from fchv_dae.components.electrical import Capacitor, ConstantVoltage, Ground
from fchv_dae.core import SolverOptions, System, compile_model
from fchv_dae.core.solver import cache
import numpy as np

s = System("rc", src=ConstantVoltage(V=10.0), r=MyResistor(), c=Capacitor(C=1e-3),
           gnd=Ground())
s.connect(s.src.p, s.r.p)
s.connect(s.r.n, s.c.p)
s.connect(s.c.n, s.src.n, s.gnd.p)
print("key", cache.model_key(s, SolverOptions()))
compile_model(s).simulate(np.linspace(0, 0.1, 11))
print("ran")
"""
    root = Path(__file__).resolve().parents[2]
    env = dict(os.environ, PYTHONPATH=str(root), FCHV_DAE_CACHE=str(tmp_path))
    p = subprocess.run([sys.executable, "-"], input=script, text=True, env=env,
                       capture_output=True, timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    assert p.stdout.split() == ["key", "None", "ran"]
    assert list(tmp_path.glob("*.pkl")) == []
