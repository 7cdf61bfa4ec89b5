"""The DP optimum replayed in the full simulator (the forward-facing hybrid DAE):
does the optimum the quasi-static model found hold in the model it stands for?"""

from __future__ import annotations

import json

import numpy as np


def simulate_optimum(dp, params: dict | None = None, cycle=None):
    """Simulate the vehicle of a :func:`~fchv_dae.optimal` result with its optimal stack
    power as the controller's table (:class:`~fchv_dae.hcu.prescribed.PrescribedPower`,
    the step means placed at the step midpoints, held at the ends); returns the
    simulation Dataset. ``params`` adds to the DP's own parameter overrides; ``cycle``
    defaults to the DP's (by name)."""
    import fchv_dae as fd

    from ..hcu.prescribed import PrescribedPower

    t, p = dp["step_time"].values, dp["p_fc"].values
    t0, t1 = float(dp.time.values[0]), float(dp.time.values[-1])
    tt = np.concatenate([[t0], t, [t1]])
    pp = np.concatenate([[p[0]], p, [p[-1]]])
    veh = fd.vehicles.get(dp.attrs["vehicle"], controller=PrescribedPower(tt, pp))
    user = json.loads(dp.attrs.get("user_parameters", "{}") or "{}")
    return fd.simulate(veh, cycle or dp.attrs["cycle"], params={**user, **(params or {})})
