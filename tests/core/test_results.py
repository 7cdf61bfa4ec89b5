import numpy as np
import xarray as xr

from fchv_dae.core import load_netcdf, save_netcdf, simulate


def test_netcdf_round_trip_is_exact(hyst, tmp_path):
    res = simulate(hyst, np.linspace(0, 0.6, 61))
    path = tmp_path / "h.nc"
    save_netcdf(res, path)
    back = load_netcdf(path)
    xr.testing.assert_identical(res, back)
    assert back.attrs["n_events"] == res.sizes["event"] > 0
    assert list(tmp_path.iterdir()) == [path]  # no temporary file left behind


def test_provenance(rc):
    res = simulate(rc, [0.0, 0.1])
    import json

    import fchv_dae

    assert res.attrs["fchv_dae_version"] == fchv_dae.__version__
    opts = json.loads(res.attrs["solver_options"])
    assert opts["reltol"] > 0
    assert json.loads(res.attrs["parameters"])["r.R"] == 100.0
