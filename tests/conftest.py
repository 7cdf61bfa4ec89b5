"""Test-session settings."""

import os
import tempfile


def pytest_configure(config):
    # compiled models cached in a folder of this session only, never the user's
    # ~/.cache (the suite then also runs every later model build through the cache)
    if "FCHV_DAE_CACHE" not in os.environ:
        os.environ["FCHV_DAE_CACHE"] = tempfile.mkdtemp(prefix="fchv-dae-cache-")
