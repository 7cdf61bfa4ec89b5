"""An evaluation record of a study: its schema (:class:`Record`, pydantic: the field,
the study's cycles and design box, the key) and the text of its part file (the
record and the SHA-256 of its canonical JSON). :mod:`fchv_dae.study.store` keeps
records; see its docstring for why they are checked."""

from __future__ import annotations

import hashlib
import json
import math
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, ValidationInfo, model_validator

from fchv_dae.study.spec import Study, metric_name_ok

#: Roles of the evaluations (those the kinds ask for).
ROLES = ("baseline", "design", "confirm", "sweep", "direct")


def point_id(point: np.ndarray | None) -> str:
    """``"default"`` or the point's values to 12 digits (the key after ``@``)."""
    return "default" if point is None else ",".join(f"{float(v):.12g}" for v in point)


def _plain(value: Any) -> Any:
    """A numpy scalar in a record as the Python number it holds (for JSON)."""
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"{type(value).__name__} in a study record")


def _canonical(rec: dict) -> str:
    return json.dumps(rec, sort_keys=True, default=_plain)


def _digest(rec: dict) -> str:
    return hashlib.sha256(_canonical(rec).encode()).hexdigest()


def part_text(rec: dict) -> str:
    """The text of a part file: the record and the SHA-256 of its canonical JSON."""
    return json.dumps({"record": rec, "sha256": _digest(rec)}, sort_keys=True, default=_plain)


class Record(BaseModel):
    """One evaluation, as a part holds it and as an archive row reads; validated with
    ``context={"study": Study}`` (see the module's docstring)."""

    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=True)
    key: str = Field(min_length=3, max_length=10_000)
    status: Literal["ok", "invalid", "failed"]
    message: str = Field(max_length=10_000)
    role: Literal[ROLES]  # type: ignore[valid-type]
    round: int = Field(ge=0, le=1_000_000)
    cycle: str
    elapsed_s: float = Field(ge=0.0, allow_inf_nan=False)
    x: dict[str, float]
    metrics: dict[str, float]

    @model_validator(mode="after")
    def _in_the_study(self, info: ValidationInfo) -> Record:
        study: Study = (info.context or {})["study"]
        if self.cycle not in study.cycles:
            raise ValueError(f"cycle {self.cycle!r} is not a cycle of the study "
                             f"({', '.join(study.cycles)})")
        point: list[float] | None = None
        if self.x:
            names = study.variable_names
            if set(self.x) != set(names):
                raise ValueError(f"design values for {sorted(self.x)}; the study's variables "
                                 f"are {names}")
            point = [float(self.x[n]) for n in names]
            for v, value in zip(study.variables, point, strict=True):
                tol = 1e-9 * (v.max - v.min)
                if not v.min - tol <= value <= v.max + tol:
                    raise ValueError(f"{v.path} = {value!r} lies outside the design box "
                                     f"[{v.min:g}, {v.max:g}]")
                if v.integer and value != round(value):
                    raise ValueError(f"{v.path} = {value!r} is not a whole number")
        expected = f"{self.cycle}@{point_id(point)}"
        if self.key != expected:
            raise ValueError(f"key {self.key!r} does not agree with its cycle and design "
                             f"values ({expected!r})")
        for m, value in self.metrics.items():
            if not metric_name_ok(m):
                raise ValueError(f"{m!r} is not a metric name")
            if self.status == "ok" and not math.isfinite(value):
                raise ValueError(f"{m} = {value} is not finite, yet the status is ok")
        return self


def check_record(rec: Any, study: Study) -> dict:
    """``rec`` validated by :class:`Record` against ``study`` (a plain dict), or
    ValueError with the first problem in one line."""
    try:
        return Record.model_validate(rec, context={"study": study}).model_dump()
    except ValidationError as exc:
        e = exc.errors()[0]
        where = ".".join(map(str, e["loc"]))
        msg = e["msg"].removeprefix("Value error, ")
        raise ValueError(f"{where}: {msg}" if where else msg) from None
