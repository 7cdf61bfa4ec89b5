"""One compiled model used by several threads at once (a threaded Dask worker shares the
vehicle it caches): every run gets its own numbers."""

import threading

import numpy as np

from fchv_dae.core import compile_model

from .conftest import hysteresis_circuit


def test_concurrent_runs_on_one_model_match_the_serial_runs():
    m = compile_model(hysteresis_circuit())
    t = np.linspace(0, 1, 101)
    values = [80.0, 100.0, 120.0, 140.0]  # r1.R: other time constants, other event times
    serial = {R: m.simulate(t, params={"r1.R": R})["c.v"].values for R in values}
    got, errors = {}, []

    def work(R):
        try:
            for _ in range(3):
                got.setdefault(R, []).append(m.simulate(t, params={"r1.R": R})["c.v"].values)
        except Exception as exc:  # noqa: BLE001 - reported below
            errors.append(exc)

    threads = [threading.Thread(target=work, args=(R,)) for R in values]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    assert not errors
    for R in values:
        for run in got[R]:
            np.testing.assert_array_equal(run, serial[R])
