"""Test-session settings."""

import os
import tempfile


def pytest_configure(config):
    # under the mutation check (mutmut runs the tests inside mutants/, every mutant in
    # the same source files, chosen at run time): no model cache, whose key is the
    # source and would serve one mutant's model to another (docs/mutation.md)
    if os.path.basename(os.getcwd()) == "mutants" or "MUTANT_UNDER_TEST" in os.environ:
        os.environ["FCHV_DAE_CACHE"] = "off"
    # compiled models cached in a folder of this session only, never the user's
    # ~/.cache (the suite then also runs every later model build through the cache)
    if "FCHV_DAE_CACHE" not in os.environ:
        os.environ["FCHV_DAE_CACHE"] = tempfile.mkdtemp(prefix="fchv-dae-cache-")
    # every model of the session kept (the suite builds ~100; with the default 32 the
    # paper vehicle's entries were removed and built again by later test modules)
    os.environ.setdefault("FCHV_DAE_CACHE_KEEP", "1000")
