"""Driver on the whole paper vehicle: tracks a ramp-and-hold schedule."""

import numpy as np
import pytest

import fchv_dae as fd


@pytest.fixture(scope="module")
def ramp_run():
    cycle = fd.cycles.from_breakpoints([(0, 0), (5, 0), (25, 50), (60, 50)], name="ramp")
    return fd.simulate(fd.vehicles.paper_fchv(), cycle)


def test_driver_tracks_hold_speed(ramp_run):
    ds = ramp_run
    err_kmh = np.abs(ds["speed"].values - ds["speed_ref"].values) * 3.6
    after = ds.time.values > 30.0
    assert after.sum() >= 29
    # 0.5 km/h: the spec's tracking band after the ramp-to-hold transient (PI with
    # 0.5 s closed loop and 2 s integral time settles within ~5 s of the corner)
    assert np.max(err_kmh[after]) < 0.5
    assert ds["speed_ref"].values[-1] * 3.6 == pytest.approx(50.0, rel=1e-12)


def test_pedal_stays_in_range(ramp_run):
    ap = ramp_run["ap"].values
    assert np.all(np.isfinite(ap))
    assert np.all(ap >= -1.0) and np.all(ap <= 1.0)
