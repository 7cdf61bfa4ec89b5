"""Every script in examples/ runs (issue #15, item 4), on the short ECE15 cycle so
CI stays short; each is run as ``python examples/NAME.py ECE15`` would run it."""

import runpy
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
SCRIPTS = sorted(p.name for p in EXAMPLES.glob("*.py"))


def test_the_examples_are_there():
    assert {"paper_vehicle.py", "compare_parameters.py", "own_component.py",
            "inspect_equations.py", "small_study.py"} <= set(SCRIPTS)


@pytest.mark.parametrize("script", SCRIPTS)
def test_example_runs(script, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "argv", [str(EXAMPLES / script), "ECE15"])
    runpy.run_path(str(EXAMPLES / script), run_name="__main__")
    out = capsys.readouterr().out
    assert out.strip()
    for line in out.splitlines():
        if line.startswith("wrote "):
            for name in line[len("wrote "):].split(" (")[0].split(" and "):
                assert (tmp_path / name.strip()).stat().st_size > 0, name


def test_readme_shows_fd_plot_and_points_to_the_examples():
    readme = (EXAMPLES.parent / "README.md").read_text()
    assert "fd.plot(ds)" in readme and "fd.plot([" in readme
    assert "examples/" in readme
    assert all(name in readme for name in SCRIPTS)
