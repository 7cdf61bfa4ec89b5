"""The registry of named drive cycles: :func:`get`, :func:`names`, :func:`summary_table`."""

from __future__ import annotations

import difflib
import re
from collections.abc import Callable
from functools import lru_cache
from importlib import resources
from typing import Any

from fchv_dae.cycles.drivecycle import DriveCycle
from fchv_dae.cycles.files import read_table
from fchv_dae.cycles.nedc import ece15, eudc, nedc
from fchv_dae.errors import CycleError

__all__ = ["get", "names", "summary_table"]

# name -> (file, source, description) of the packaged 1 Hz tables in ./data
_PACKAGED: dict[str, tuple[str, str, str]] = {
    "UDDS": (
        "udds.csv",
        "US EPA, 40 CFR 86 Appendix I(a) (Urban Dynamometer Driving Schedule); "
        "packaged table udds.csv",
        "Urban Dynamometer Driving Schedule (FTP-72, LA-4): US city driving",
    ),
    "HWFET": (
        "hwfet.csv",
        "US EPA, 40 CFR 600 (Highway Fuel Economy Test); packaged table hwfet.csv",
        "Highway Fuel Economy Test: US highway driving below 60 mph",
    ),
    "US06": (
        "us06.csv",
        "US EPA, 40 CFR 86 Appendix I (US06 Supplemental FTP); packaged table us06.csv",
        "US06 Supplemental FTP: aggressive, high-speed and high-acceleration driving",
    ),
    "WLTC3a": (
        "wltc_class3a.csv",
        "UNECE GTR No. 15, Annex 1 (WLTC class 3a); packaged table wltc_class3a.csv",
        "WLTC class 3a (v_max < 120 km/h version): low, medium, high and extra-high phases",
    ),
    "WLTC3b": (
        "wltc_class3b.csv",
        "UNECE GTR No. 15, Annex 1 (WLTC class 3b); packaged table wltc_class3b.csv",
        "WLTC class 3b (v_max >= 120 km/h version): low, medium, high and extra-high phases",
    ),
}

_BUILT: dict[str, Callable[[], DriveCycle]] = {"NEDC": nedc, "ECE15": ece15, "EUDC": eudc}

_CANONICAL: tuple[str, ...] = ("NEDC", "ECE15", "EUDC", "UDDS", "HWFET", "US06", "WLTC3a", "WLTC3b")

# extra spellings (already normalised: lower case, letters and digits only)
_ALIASES = {
    "ece": "ECE15",
    "udc": "ECE15",
    "ftp72": "UDDS",
    "la4": "UDDS",
    "hfet": "HWFET",
    "wltcclass3a": "WLTC3a",
    "wltcclass3b": "WLTC3b",
}


def _key(name: str) -> str:
    """Normalise a cycle name: lower case, without '-', '_', spaces and other punctuation."""
    return re.sub(r"[^0-9a-z]", "", name.lower())


_LOOKUP = {_key(n): n for n in _CANONICAL} | _ALIASES


def names() -> list[str]:
    """The canonical names of the registered cycles.

    Examples
    --------
    >>> names()
    ['NEDC', 'ECE15', 'EUDC', 'UDDS', 'HWFET', 'US06', 'WLTC3a', 'WLTC3b']
    """
    return list(_CANONICAL)


@lru_cache(maxsize=16)  # more than the number of registered cycles
def _load(canonical: str) -> DriveCycle:
    """Build or read a registered cycle once; cycles are immutable, so sharing is safe."""
    if canonical in _BUILT:
        return _BUILT[canonical]()
    file, source, description = _PACKAGED[canonical]
    text = (resources.files("fchv_dae.cycles") / "data" / file).read_text(encoding="utf-8")
    return read_table(
        text,
        origin=f"packaged table {file}",
        name=canonical,
        source=source,
        description=description,
        time_col="time_s",
        speed_col="speed_mps",
        grade_col="grade",
    )


def get(name: str) -> DriveCycle:
    """A registered drive cycle by name.

    The name is matched ignoring case, ``-``, ``_`` and spaces, so ``"ece-15"``,
    ``"wltc_3b"``, ``"WLTC3b"`` and ``"wltc class 3b"`` all work. Packaged tables
    are read once and cached.

    Parameters
    ----------
    name : str
        One of :func:`names` (or a spelling of it).

    Returns
    -------
    DriveCycle
        The cycle, speeds in m/s.

    Raises
    ------
    CycleError
        Unknown name; the message lists the valid names.

    Examples
    --------
    >>> get("nedc").duration
    1180.0
    >>> get("wltc class 3b").name
    'WLTC3b'
    """
    if not isinstance(name, str):
        raise CycleError(
            f"drive cycle name must be a string, got {type(name).__name__}; "
            f"use one of {', '.join(_CANONICAL)}"
        )
    canonical = _LOOKUP.get(_key(name))
    if canonical is None:
        close = difflib.get_close_matches(_key(name), list(_LOOKUP), n=1)
        hint = f" (did you mean {_LOOKUP[close[0]]!r}?)" if close else ""
        raise CycleError(
            f"unknown drive cycle {name!r}{hint}; valid names are {', '.join(_CANONICAL)} "
            f"(case, '-', '_' and spaces are ignored); for your own table use "
            f"fchv_dae.cycles.from_csv(path)"
        )
    return _load(canonical)


def summary_table() -> list[dict[str, Any]]:
    """One row per registered cycle: its length, speeds, size and source.

    Returns
    -------
    list of dict
        Keys ``name``, ``duration_s``, ``distance_km``, ``max_speed_kmh``,
        ``mean_speed_kmh``, ``points`` and ``source``, in the order of :func:`names`.

    Examples
    --------
    >>> row = summary_table()[0]
    >>> row["name"], row["duration_s"], row["points"], round(row["distance_km"], 3)
    ('NEDC', 1180.0, 122, 11.028)
    """
    rows = []
    for canonical in _CANONICAL:
        cycle = get(canonical)
        rows.append(
            {
                "name": cycle.name,
                "duration_s": cycle.duration,
                "distance_km": cycle.distance_km,
                "max_speed_kmh": cycle.max_speed_kmh,
                "mean_speed_kmh": cycle.mean_speed_kmh,
                "points": int(cycle.time.size),
                "source": cycle.source,
            }
        )
    return rows
