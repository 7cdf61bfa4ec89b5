"""`fchv simulate --cycle A,B,Cx3`: several cycles in one command, repeats as one run."""

import importlib

import pytest
import xarray as xr

import fchv_dae as fd
from fchv_dae import cli, cycles
from fchv_dae.errors import CycleError


def test_repeat_joins_a_cycle_to_itself():
    one = cycles.get("ECE15")
    three = cycles.repeat(one, 3)
    assert three.name == "ECE15x3" and three.duration == 3 * one.duration
    assert three.distance_km == pytest.approx(3 * one.distance_km, rel=1e-12)
    assert three.time.size == 3 * one.time.size - 2  # joint points once
    assert cycles.repeat(one, 1) is one
    for bad in (0, -1, 2.5, True):
        with pytest.raises(CycleError, match="whole number"):
            cycles.repeat(one, bad)


def test_cycle_lists_and_repeats_are_parsed():
    assert [c.name for c in cli.inputs._cycles("ECE15, eudc,UDDSx3")] == ["ECE15", "EUDC", "UDDSx3"]
    assert [c.name for c in cli.inputs._cycles("ECE15")] == ["ECE15"]
    assert cli.cycle_path("out/runs.nc", "UDDSx3") == "out/runs_UDDSx3.nc"
    assert cli.cycle_path("runs.nc", "my cycle") == "runs_my_cycle.nc"


@pytest.mark.parametrize("arg, message", [
    ("ECE15,,EUDC", "empty name"),
    ("ECE15,ECE15", "twice"),
    ("ECE15,NOPE", "unknown drive cycle"),
    ("ECE15x0", "whole number"),
])
def test_bad_cycle_lists_are_one_line_before_any_run(arg, message, monkeypatch, capsys):
    monkeypatch.setattr(fd, "simulate", lambda *a, **k: pytest.fail("ran"))
    assert cli.main(["simulate", "--cycle", arg]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error: CycleError") and message in err


@pytest.mark.parametrize("option", ["--out", "--plot"])
def test_bad_outputs_of_several_cycles_before_any_run(option, tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(fd, "simulate", lambda *a, **k: pytest.fail("ran"))
    name = "x.nc" if option == "--out" else "x.png"
    for path in (tmp_path / "nodir" / name, tmp_path):
        assert cli.main(["simulate", "--cycle", "ECE15,EUDC", option, str(path)]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "OutputError" in err
    assert not list(tmp_path.iterdir())


@pytest.fixture(scope="module")
def several(tmp_path_factory):
    folder = tmp_path_factory.mktemp("several")
    out = folder / "runs.nc"
    cap = pytest.MonkeyPatch()
    try:
        import io
        import sys

        buf = io.StringIO()
        cap.setattr(sys, "stdout", buf)
        code = cli.main(["simulate", "--cycle", "ECE15,EUDC", "--out", str(out)])
    finally:
        cap.undo()
    return code, buf.getvalue(), folder


def test_several_cycles_one_table_and_one_file_each(several):
    code, text, folder = several
    assert code == 0
    lines = text.splitlines()
    assert lines[0] == "paper_fchv (hcu) on 2 cycles: ECE15, EUDC"
    header = lines[1].split()
    assert header[0] == "cycle" and "distance" in header and "RMSE" in header
    assert "H2" in lines[1] and "corr." in lines[1] and "SOC end" in lines[1]
    assert lines[2].split()[0] == "ECE15" and lines[3].split()[0] == "EUDC"
    assert lines[4:] == [f"wrote {folder / 'runs_ECE15.nc'}", f"wrote {folder / 'runs_EUDC.nc'}"]
    assert sorted(p.name for p in folder.iterdir()) == ["runs_ECE15.nc", "runs_EUDC.nc"]


def test_several_cycles_equal_the_single_runs(several):
    _, text, folder = several
    veh = fd.vehicles.paper_fchv()
    rows = {ln.split()[0]: ln.split() for ln in text.splitlines()[2:4]}
    for name in ("ECE15", "EUDC"):
        single = fd.simulate(veh, name)
        with xr.open_dataset(folder / f"runs_{name}.nc") as ds:
            assert ds.attrs["cycle"] == name
            for key in ("h2_consumed_g", "h2_corrected_g", "soc_final", "distance_km"):
                assert ds.attrs[key] == pytest.approx(single.attrs[key], rel=1e-12, abs=0)
        assert f"{single.attrs['h2_consumed_g']:.2f}" in rows[name]
        assert f"{single.attrs['soc_final']:.4f}" in rows[name]


def test_a_single_cycle_keeps_its_output(capsys, monkeypatch):
    sim = importlib.import_module("fchv_dae.simulation")
    calls = []
    real = sim.simulate

    def counting(*a, **k):
        calls.append(a[1].name)
        return real(*a, **k)

    monkeypatch.setattr(fd, "simulate", counting)
    assert cli.main(["simulate", "--cycle", "ECE15x2"]) == 0
    text = capsys.readouterr().out
    assert calls == ["ECE15x2"]  # one run of the joined cycle
    lines = text.splitlines()
    assert lines[0] == "paper_fchv (hcu) on ECE15x2 (390 s, 2.037 km)"
    assert lines[1].startswith("  hydrogen consumed") and "cycle" not in text.split()
    assert lines[-1].startswith("  time per mode [s]:")
