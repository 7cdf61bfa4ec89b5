"""A vehicle from a TOML file (issue #29 item 1): a registered base, its builder's
options, parameter values with units; in the CLI, in studies and from Python."""

from __future__ import annotations

import warnings
from pathlib import Path

import pytest

import fchv_dae as fd
from fchv_dae.cli import main
from fchv_dae.errors import ParameterError, StudyError

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "my_vehicle.toml"

CAR = """
[vehicle]
base = "paper_fchv"
name = "my_car"
[options]
tyres = "slip"
[parameters]
"body.mass" = "900 kg"
"stack.n_cells" = 110
"hcu.p_threshold" = "8 kW"
"""
SETS = ["body.mass=900", "stack.n_cells=110", "hcu.p_threshold=8000"]


@pytest.fixture
def car(tmp_path):
    path = tmp_path / "my_car.toml"
    path.write_text(CAR)
    return path


def test_values_become_defaults(car):
    v = fd.vehicles.get(str(car))
    assert type(v).__name__ == "FCHV" and v.name == "my_car"
    assert v.body.value("mass") == 900.0 and v.stack.value("n_cells") == 110.0
    rows = {r["path"]: r["default"] for r in fd.vehicles.parameter_table(v)}
    assert rows["hcu.p_threshold"] == 8000.0
    assert rows["driver.m_est"] > 900.0  # derived from body.mass: follows it
    with pytest.raises(ParameterError, match="'hcu' is another controller"):
        fd.vehicles.from_file(car, controller="ecms")  # options over the file's
    assert "my_car" not in fd.vehicles.names()  # fchv vehicles: the built-in ones


def test_example_file_loads():
    v = fd.vehicles.from_file(EXAMPLE)
    assert type(v.energy_controller).__name__ == "ECMS"
    assert v.body.value("mass") == 900.0 and v.battery.value("soc0") == pytest.approx(0.6)


def _one_line(exc) -> str:
    text = str(exc.value)
    assert "\n" not in text
    return text


@pytest.mark.parametrize("text, needle", [
    ("colour = 'red'\n" + CAR, "colour: unknown key"),
    (CAR.replace("name =", "nmae ="), "vehicle.nmae: unknown key; did you mean 'name'?"),
    (CAR + '"body.mas" = 800\n', "parameters.\"body.mas\": not a parameter of paper_fchv; "
                                 "did you mean 'body.mass'"),
    (CAR.replace('"8 kW"', '"8 km/h"'), 'parameters."hcu.p_threshold" = \'8 km/h\': a power '
                                        'is expected (unit W), got a speed'),
    (CAR.replace('"900 kg"', '"9 kg"'), 'parameters."body.mass" = \'9 kg\' is outside its '
                                        'bounds [100.0, 60000.0] kg'),
    (CAR.replace("= 110", "= 110.5"), "must be a whole number"),
    (CAR.replace('base = "paper_fchv"', 'base = "papr_fchv"'),
     "vehicle.base: unknown vehicle 'papr_fchv'; did you mean 'paper_fchv'?"),
    (CAR.replace('tyres = "slip"', 'tyre = "slip"'),
     "options.tyre: not an option of paper_fchv; did you mean 'tyres'?"),
    (CAR.replace('tyres = "slip"', 'tyres = "soft"'), "options: paper_fchv(tyres='soft')"),
    (CAR.replace('"900 kg"', "true"), 'parameters."body.mass"'),
    (CAR + '"driver.m_est" = 900\n', "derived"),
])
def test_errors_name_the_field(tmp_path, text, needle):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ParameterError) as e:
        fd.vehicles.get(str(path))
    assert _one_line(e).startswith(f"{path}: ") and needle in str(e.value), str(e.value)


def test_missing_file(tmp_path, capsys):
    with pytest.raises(ParameterError, match="vehicle file .*nowhere.toml' not found"):
        fd.vehicles.get(str(tmp_path / "nowhere.toml"))
    assert main(["simulate", "--cycle", "ECE15", "--vehicle", "nowhere.toml"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["error: ParameterError: vehicle file 'nowhere.toml' not found (a registered "
                   "vehicle name or a .toml vehicle file; see fchv vehicles)"]


def test_file_equals_set_on_ece15(car, capsys):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        a = fd.simulate(fd.vehicles.get(str(car)), "ECE15", variables=[])
        b = fd.simulate(fd.vehicles.paper_fchv(), "ECE15", variables=[],
                        params=dict(s.split("=") for s in SETS))
    assert a.attrs["h2_consumed_g"] == pytest.approx(b.attrs["h2_consumed_g"], rel=1e-12)
    assert a.attrs["vehicle"] == "my_car" and a.attrs["vehicle_base"] == "paper_fchv"
    assert fd.vehicles.presentation(a) is fd.vehicles.presentation("paper_fchv")
    assert main(["simulate", "--cycle", "ECE15", "--vehicle", str(car)]) == 0
    by_file = capsys.readouterr().out.splitlines()[1:]
    assert main(["simulate", "--cycle", "ECE15", *[f"--set={s}" for s in SETS]]) == 0
    assert capsys.readouterr().out.splitlines()[1:] == by_file
    assert f"{a.attrs['h2_consumed_g']:.2f}" in by_file[0]


STUDY = """
[study]
name = "file-vehicle"
vehicle = "my_car.toml"
kind = "sweep"
cycles = ["ECE15"]
baseline = false
[variables]
"battery.soc0" = {{ min = 0.6, max = 0.7 }}
[objective]
minimize = "h2_consumed_g"
[design]
method = "full-factorial"
levels = 2
"""


def test_study_with_a_vehicle_file(car, tmp_path, monkeypatch, capsys):
    (tmp_path / "sweep.toml").write_text(STUDY.replace("{{", "{").replace("}}", "}"))
    other = tmp_path / "elsewhere"
    other.mkdir()
    monkeypatch.chdir(other)  # the vehicle file is found beside the study file
    spec = fd.study.Study.from_toml(tmp_path / "sweep.toml")
    assert spec.vehicle == str(car.resolve())
    assert main(["study", "run", str(tmp_path / "sweep.toml"), "--workers", "2"]) == 0
    out = capsys.readouterr().out
    assert "failed 0, invalid 0" in out, out
    ds = fd.study.load("sweep.nc")
    assert main(["study", "show", "sweep.nc"]) == 0
    h2 = sorted(float(x) for x in ds["h2_consumed_g"].values.ravel() if x == x)
    assert len(h2) == 2 and h2[0] < h2[1]


def test_study_missing_vehicle_file(tmp_path):
    (tmp_path / "sweep.toml").write_text(STUDY.replace("{{", "{").replace("}}", "}"))
    with pytest.raises(StudyError, match="study.vehicle: vehicle file 'my_car.toml' not found"):
        fd.study.Study.from_toml(tmp_path / "sweep.toml")
