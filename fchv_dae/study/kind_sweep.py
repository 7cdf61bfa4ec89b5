"""``kind = "sweep"``: a full-factorial grid or Latin hypercube, no fit, for maps and
sensitivity plots; the best point is reported. ``[design]``: method (full-factorial |
latin-hypercube), levels (default 5), points (hypercube), seed."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from fchv_dae.study import doe
from fchv_dae.study.kinds import Context, point_id
from fchv_dae.study.spec import Model, Study


class Design(Model):
    method: Literal["full-factorial", "latin-hypercube"] = "full-factorial"
    levels: int = Field(5, ge=2, le=101)
    points: int | None = Field(None, ge=1, le=10_000)
    seed: int = Field(0, ge=0)

    @model_validator(mode="after")
    def _points(self) -> Design:
        if self.method == "latin-hypercube" and self.points is None:
            raise ValueError("a latin-hypercube sweep needs points = N")
        return self


class Options(Model):
    design: Design = Design()


def planned(study: Study) -> int:
    d = study.options.design
    n = d.points if d.method == "latin-hypercube" else doe.grid_size(study.variables, d.levels)
    return (n + int(study.baseline)) * len(study.cycles)


def run(study: Study, ctx: Context) -> None:
    if study.baseline:
        ctx.evaluate([None], "baseline", 0, defer=True)
    d = study.options.design
    pts = doe.generate(study.variables, d.method, "linear", d.points, d.seed, d.levels)
    recs = ctx.evaluate(list(pts), "sweep", 0)
    ranked = sorted((m[1] > 0, m[1], m[0], i) for i, r in enumerate(recs)
                    if (m := ctx.measure(r)) is not None)
    if ranked:
        ctx.store.set_attr("optimum", point_id(pts[ranked[0][3]]))
