"""What the commands read: the vehicle, ``--set``, cycles (repeats, several), and
the output paths checked before any work."""

from __future__ import annotations

import os
import re

from ..errors import FchvError


def _vehicle(a):
    """The vehicle of a command: ``--vehicle`` (default the registry's
    :data:`~fchv_dae.vehicles.DEFAULT`) with ``--controller`` if given."""
    from .. import vehicles

    a.vehicle = a.vehicle or vehicles.DEFAULT
    options = {"controller": a.controller} if getattr(a, "controller", None) else {}
    return vehicles.get(a.vehicle, **options)


def _parse_set(items):
    out = {}
    for it in items or []:
        if "=" not in it:
            raise FchvError(f"--set expects PATH=VALUE, got {it!r}")
        k, v = it.split("=", 1)
        try:
            out[k.strip()] = float(v)
        except ValueError:  # a quantity ("8kW", "900 kg"): converted to the parameter's
            out[k.strip()] = v.strip()  # unit by simulation.check_params
    return out


def _cycle(arg, speed_unit=None):
    from .. import cycles

    if os.path.exists(arg) or arg.lower().endswith(".csv"):
        return cycles.from_csv(arg, speed_unit=speed_unit)
    return cycles.get(arg)


def _check_outputs(a):
    """Output paths checked before the simulation (a run is not lost at its end)."""
    from ..files import check_output_path

    if a.out:
        check_output_path(a.out, "--out", suffix=".nc")
    if a.plot:
        _check_figure(a.plot, "--plot")


def _check_figure(path, option: str) -> None:
    """A figure path checked before the work: writable, and a format matplotlib knows."""
    from ..errors import OutputError
    from ..files import check_output_path

    check_output_path(path, option)
    ext = os.path.splitext(path)[1].lower().lstrip(".")
    from matplotlib.figure import Figure

    kinds = Figure().canvas.get_supported_filetypes()
    if ext not in kinds:
        raise OutputError(f"{option} {path!r}: unknown figure format {ext or '(none)'!r}; "
                          f"end the name with one of {', '.join('.' + k for k in kinds)}")


def _partial_path(out: str) -> str:
    """``<root>.partial.nc`` beside ``out`` (the root shortened if the name would be
    too long for the file system)."""
    from ..files import name_max

    root, ext = os.path.splitext(out)
    folder, base = os.path.split(root)
    tail = f".partial{ext or '.nc'}"
    limit = name_max(os.path.abspath(folder or "."))
    while base[1:] and len(os.fsencode(base + tail)) > limit:
        base = base[:-1]
    return os.path.join(folder, base + tail)


def _max_bytes(a):
    from ..errors import OutputError

    mb = a.max_output_mb
    if mb is None:
        from ..simulation import MAX_OUTPUT_BYTES

        return MAX_OUTPUT_BYTES
    if not mb > 0 or mb != mb:
        raise OutputError(f"--max-output-mb {mb:g} must be a positive number of megabytes")
    return mb * 1e6


def _kept_variables(a, veh):
    """``--vars`` plus what the figure draws when ``--plot`` is given (None: all)."""
    keep = a.vars
    if keep is not None and a.plot:
        from ..plot import plot_variables

        keep = f"{keep},{','.join(plot_variables(veh))}"  # what the figure draws
    return keep


#: ``<cycle>x<n>``: a cycle driven n times back to back
_REPEAT = re.compile(r"^(?P<base>.+?)\s*[x\u00d7](?P<n>\d+)$", re.IGNORECASE)


def _cycles(arg, speed_unit=None) -> list:
    """The cycles of ``--cycle``: names or CSV paths separated by commas, each one
    possibly ``<cycle>x<n>`` (:func:`fchv_dae.cycles.repeat`). An existing file is one
    cycle whatever its name."""
    from .. import cycles
    from ..errors import CycleError

    if os.path.exists(arg):
        return [_cycle(arg, speed_unit)]
    parts = [p.strip() for p in arg.split(",")]
    if not all(parts):
        raise CycleError(f"--cycle {arg!r}: an empty name between commas; give names such "
                         "as NEDC,UDDS,HWFET")
    out = []
    for part in parts:
        m = _REPEAT.match(part)
        if m and not os.path.exists(part):
            out.append(cycles.repeat(_cycle(m["base"].strip(), speed_unit), int(m["n"])))
        else:
            out.append(_cycle(part, speed_unit))
    seen = set()
    for c in out:
        if c.name in seen:
            raise CycleError(f"--cycle {arg!r} names {c.name} twice; a repeat is written "
                             f"{c.name}x2")
        seen.add(c.name)
    return out


def cycle_path(path: str, cycle_name: str) -> str:
    """The file of one cycle of several: ``runs.nc`` -> ``runs_NEDC.nc`` (characters of
    the cycle name other than letters, digits, '-' and '.' become '_')."""
    root, ext = os.path.splitext(path)
    safe = re.sub(r"[^\w.-]", "_", cycle_name)
    return f"{root}_{safe}{ext}"
