"""Test-session settings."""

import os
import tempfile


def pytest_configure(config):
    # compiled models cached in a folder of this session only, never the user's
    # ~/.cache (the suite then also runs every later model build through the cache)
    # under the mutation check (mutmut runs the tests inside mutants/, every mutant in
    # the same source files, chosen at run time): no model cache, whose key is the
    # source and would serve one mutant's model to another (docs/mutation.md)
    if os.path.basename(os.getcwd()) == "mutants" or "MUTANT_UNDER_TEST" in os.environ:
        os.environ["FCHV_DAE_CACHE"] = "off"
    if "FCHV_DAE_CACHE" not in os.environ:
        os.environ["FCHV_DAE_CACHE"] = tempfile.mkdtemp(prefix="fchv-dae-cache-")
    # the models run on CasADi's virtual machine, not compiled with gcc: the compiled
    # integrators give the same Dataset bit for bit (tests/core/test_methods.py, which
    # with every other test of tests/core and the compile tests runs with the compiler
    # on: tests/core/conftest.py), and the suite's ~40 models cost 1.7-2.4 s of gcc each
    # (951 tests on 2 cores: 4:48 with the compiler, 4:18 without, same results)
    # every model of the session kept (the suite builds ~100; with the default 32 the
    # paper vehicle's entries were removed and built again by later test modules)
    os.environ.setdefault("FCHV_DAE_CACHE_KEEP", "1000")
    if "FCHV_DAE_JIT" not in os.environ:
        os.environ["FCHV_DAE_JIT"] = "off"
