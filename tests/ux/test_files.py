"""Output files honour the umask (issue #15, item 2): mkstemp's 0600 is gone."""

import os
import stat

import numpy as np
import pytest
import xarray as xr

from fchv_dae.core import save_netcdf
from fchv_dae.files import atomic_write


@pytest.fixture
def umask():
    def set_(mask):
        old = os.umask(mask)
        restore.append(old)

    restore = []
    yield set_
    for old in reversed(restore):
        os.umask(old)


def _mode(path):
    return stat.S_IMODE(os.stat(path).st_mode)


@pytest.mark.parametrize("mask, expected", [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_new_file_gets_0666_less_the_umask(tmp_path, umask, mask, expected):
    umask(mask)
    path = tmp_path / "out.txt"
    atomic_write(path, lambda tmp: open(tmp, "w").write("x"))
    assert _mode(path) == expected


def test_netcdf_result_is_world_readable_under_022(tmp_path, umask):
    umask(0o022)
    ds = xr.Dataset({"v": ("time", np.arange(3.0), {"units": "m/s", "long_name": "v"})},
                    coords={"time": ("time", np.arange(3.0), {"units": "s"})})
    save_netcdf(ds, tmp_path / "r.nc")
    assert _mode(tmp_path / "r.nc") == 0o644
    assert [p.name for p in tmp_path.iterdir()] == ["r.nc"]


def test_replacing_a_file_keeps_its_mode(tmp_path, umask):
    umask(0o022)
    path = tmp_path / "out.txt"
    path.write_text("old")
    os.chmod(path, 0o640)
    atomic_write(path, lambda tmp: open(tmp, "w").write("new"))
    assert path.read_text() == "new" and _mode(path) == 0o640
