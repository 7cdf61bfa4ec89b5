"""The generic layers name no vehicle (issue #27): no component path, mode name or
vehicle variable of the paper vehicle appears as a string in core/, simulation.py,
metrics.py, plot.py, inspect.py, study/, the CLI or optimal/ (docstrings aside:
their examples use the paper vehicle). What a vehicle, a component or a controller
knows, it declares (fchv_dae/vehicles/, components/, hcu/)."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import fchv_dae
import fchv_dae as fd
from fchv_dae.metrics import DRIVE_ROLES
from fchv_dae.simulation import CYCLE_ROLES

ROOT = Path(fchv_dae.__file__).parent
GENERIC = ["core", "simulation.py", "metrics.py", "plot.py", "inspect.py", "study", "cli",
           "optimal", "export.py"]


def _generic_files():
    for name in GENERIC:
        path = ROOT / name
        if path.is_dir():
            yield from sorted(path.rglob("*.py"))
        elif path.exists():
            yield path


def _strings(path: Path):
    """(line, text) of every string constant that is not a docstring."""
    tree = ast.parse(path.read_text())
    docs = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Module | ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
                docs.add(id(body[0].value))
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in docs:
            yield node.lineno, node.value


def _vocabulary():
    """The paper vehicle's words: component paths, mode names (of every registered
    controller), the roles its components declare (but those of every drive on a
    cycle: its speed, schedule, grade, distance and mode) and the metrics its
    presentation adds."""
    paths, modes, roles = set(), set(), set()
    for ctrl in fd.hcu.names():
        veh = fd.vehicles.paper_fchv(controller=ctrl)
        paths |= {c.path for c in veh.walk() if c.path}
        for comp in veh.walk():
            for d in comp.declarations().values():
                if getattr(d, "labels", None):
                    modes |= set(d.labels.values())
                if getattr(d, "role", ""):
                    roles.add(d.role)
    shown = fd.vehicles.presentation("paper_fchv")
    words = ((roles - set(DRIVE_ROLES) - set(CYCLE_ROLES)) | set(shown.fuel_metrics())
             | set(shown.store_metrics()))
    return paths, modes, words


def test_the_generic_layers_name_no_vehicle():
    paths, modes, words = _vocabulary()
    assert {"stack", "battery", "hcu"} <= paths and {"Accel_FCBat", "Standstill"} <= modes
    assert {"p_fc", "soc", "h2_mass", "h2_consumed_g"} <= words
    patterns = ([(p, re.compile(rf"(?<![\w.]){re.escape(p)}\.\w")) for p in paths]
                + [(m, re.compile(rf"\b{re.escape(m)}\b")) for m in modes]
                + [(w, re.compile(rf"(?<![\w.-]){re.escape(w)}(?![\w])")) for w in words])
    hits = []
    files = list(_generic_files())
    assert len(files) > 20
    for path in files:
        for line, text in _strings(path):
            for word, pat in patterns:
                if pat.search(text):
                    hits.append(f"{path.relative_to(ROOT)}:{line}: {word!r} in {text[:60]!r}")
    assert not hits, "\n".join(hits)
