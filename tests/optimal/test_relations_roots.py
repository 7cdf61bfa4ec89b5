"""The quasi-static relations' root choice (fchv_dae.optimal.relations._pick), on the
battery's power balance P = E i - R i^2: two roots, the physical one the smaller,
i = (E - sqrt(E^2 - 4 R P)) / (2 R) (the one through i = 0 at P = 0). Mutation check
(docs/mutation.md): sympy happened to list the physical root first, so a choice that
ignored the branch passed every other test."""

import math
import types

import pytest
import sympy as sp

from fchv_dae.errors import ModelError
from fchv_dae.optimal.relations import _pick, _sym

COMP = types.SimpleNamespace(path="battery")
E, R, P = 200.0, 0.3, 20e3  # V, ohm, W (20 kW of a ~33 kW maximum E^2/4R)


def _roots(order):
    i, e, p = _sym(COMP, "i"), _sym(COMP, "e"), _sym(COMP, "p_elec")
    r_sym = sp.Symbol("battery.r")
    small = (e - sp.sqrt(e ** 2 - 4 * r_sym * p)) / (2 * r_sym)
    large = (e + sp.sqrt(e ** 2 - 4 * r_sym * p)) / (2 * r_sym)
    roots = [{i: small}, {i: large}]
    return roots if order == "small first" else roots[::-1], {r_sym: R}


@pytest.mark.parametrize("order", ["small first", "large first"])
def test_the_root_through_the_reference_point_is_kept(order):
    roots, subs = _roots(order)
    branch = {"i": ({"e": E, "p_elec": 0.0}, 0.0)}  # as fchv_quasi_static's battery
    (root,) = _pick(COMP, roots, branch, subs).values()
    value = float(root.xreplace({_sym(COMP, "e"): E, _sym(COMP, "p_elec"): P,
                                 sp.Symbol("battery.r"): R}))
    assert value == pytest.approx((E - math.sqrt(E * E - 4 * R * P)) / (2 * R), rel=1e-12)


@pytest.mark.parametrize("order", ["small first", "large first"])
def test_a_target_away_from_zero_picks_the_root_nearest_it(order):
    # the reference point at P = 0: roots 0 and E/R = 666.7 A; a target of 600 A is
    # nearer the large root (the distance, not its sign: |r - t|, not |r + t|)
    roots, subs = _roots(order)
    (root,) = _pick(COMP, roots, {"i": ({"e": E, "p_elec": 0.0}, 600.0)}, subs).values()
    value = float(root.xreplace({_sym(COMP, "e"): E, _sym(COMP, "p_elec"): 0.0,
                                 sp.Symbol("battery.r"): R}))
    assert value == pytest.approx(E / R, rel=1e-12)


def test_two_roots_without_a_branch_are_an_error():
    roots, subs = _roots("small first")
    with pytest.raises(ModelError, match="battery: the equations have 2 roots"):
        _pick(COMP, roots, {}, subs)


def test_the_battery_current_of_the_vehicle_is_the_physical_root():
    # the relation the DP uses (fchv_quasi_static: battery current from its no-load
    # voltage and terminal power), against the closed form, its sympy expression
    # (Relations.expr, the parameters in by value) and its knowns' order
    import fchv_dae as fd
    from fchv_dae.optimal.relations import solve_component
    from fchv_dae.vehicles.parameters import parameter_table

    veh = fd.vehicles.paper_fchv()
    values = {r["path"]: r["default"] for r in parameter_table(veh)}
    rel = solve_component(veh.battery, values, ["e", "p_elec"], ["i"],
                          branch={"i": ({"e": 200.0, "p_elec": 0.0}, 0.0)})
    r = values["battery.R"]
    for e, p in [(210.0, 15e3), (190.0, -8e3), (200.0, 0.0)]:
        want = (e - math.sqrt(e * e - 4 * r * p)) / (2 * r)
        assert float(rel["i"](e, p)) == pytest.approx(want, rel=1e-12, abs=1e-12)
        # (the knowns as _k0, _k1 in the order given)
        got = float(rel.expr["i"].xreplace({sp.Symbol("_k0"): e, sp.Symbol("_k1"): p}))
        assert got == pytest.approx(want, rel=1e-12, abs=1e-12)
    assert rel.knowns == ["e", "p_elec"]
