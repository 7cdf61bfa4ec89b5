"""Test-session settings."""

import os
import tempfile

import pytest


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


# ------------------------------------------------------------------ slow tests
# `@pytest.mark.slow`: a test of several seconds that repeats on a longer or second case
# what a test of the default run checks already (the controllers' limits on WLTC 3b
# beside UDDS, a signal's later moments beside its earlier ones). `python -m pytest -q`
# leaves them out (issue #29: a default run under 4 minutes on 2 cores); `--slow` runs
# every test, and the README's test command (CI) passes it.
def pytest_addoption(parser):
    parser.addoption("--slow", action="store_true", default=False,
                     help="also run the tests marked slow (the README's test command and "
                          "CI run every test)")


def pytest_collection_modifyitems(config, items):
    if config.getoption("--slow"):
        return
    slow = [it for it in items if it.get_closest_marker("slow") is not None]
    if slow:
        config.hook.pytest_deselected(items=slow)
        items[:] = [it for it in items if it.get_closest_marker("slow") is None]
        config._fchv_slow_left_out = len(slow)


def pytest_sessionfinish(session):
    # (pytest-xdist: the workers collect; the count reaches the controller's summary)
    if hasattr(session.config, "workeroutput"):
        session.config.workeroutput["slow_left_out"] = getattr(
            session.config, "_fchv_slow_left_out", 0)


@pytest.hookimpl(optionalhook=True)
def pytest_testnodedown(node, error):
    n = getattr(node, "workeroutput", {}).get("slow_left_out", 0)
    node.config._fchv_slow_left_out = max(getattr(node.config, "_fchv_slow_left_out", 0), n)


def pytest_terminal_summary(terminalreporter, exitstatus, config):
    n = getattr(config, "_fchv_slow_left_out", 0)
    if n:
        terminalreporter.write_line(f"{n} slow test(s) not run: `python -m pytest -q --slow` "
                                    "runs every test (the README's test command, CI)")
