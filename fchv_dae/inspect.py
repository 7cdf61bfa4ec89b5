"""Symbolic inspection of a model: equations, variables, structure and modes.

>>> import fchv_dae as fd
>>> rep = fd.inspect(fd.vehicles.paper_fchv())
>>> rep.counts()["states"] > 0
True
"""

from __future__ import annotations

import sympy as sp

from .core import flatten
from .core.flatten import FlatSystem


class Report:
    """Inspection report of a flattened model (text, LaTeX, Markdown)."""

    def __init__(self, flat: FlatSystem, component: str | None = None, mode: str | None = None):
        self.flat = flat
        self.component = component
        self.mode = mode
        self._eqs = list(flat.original_equations)
        if mode is not None:
            from .hcu import MODE_LABELS

            key = mode if mode in MODE_LABELS else mode.capitalize()
            if key not in MODE_LABELS:
                raise ValueError(f"unknown mode {mode!r}; modes: {', '.join(MODE_LABELS)}")
            rep = {sp.Symbol(n): MODE_LABELS[key] for n in flat.discretes
                   if n.endswith(".mode")}
            self._eqs = [type(e)(sp.piecewise_fold(e.lhs.xreplace(rep)),
                                 sp.piecewise_fold(e.rhs.xreplace(rep)), e.origin)
                         for e in self._eqs]
        if component:
            self._eqs = [e for e in self._eqs if e.origin == component
                         or e.origin.startswith(component + ".")
                         or (e.origin.startswith("connect(") and component in e.origin)]

    # data ---------------------------------------------------------------
    def equations(self):
        """Flattened equations (before alias elimination), with their component."""
        return list(self._eqs)

    def variables(self):
        """Every quantity with kind, unit, description and value/start."""
        out = list(self.flat.info.values())
        if self.component:
            out = [v for v in out if v.name.startswith(self.component + ".")]
        return out

    def counts(self):
        return self.flat.counts()

    def structure_text(self) -> str:
        st = self.flat.structure
        lines = [f"DAE index: {st.index}",
                 f"matched equations: {len(st.matching)} of {len(self.flat.equations)}",
                 f"BLT blocks: {len(st.blocks)}; algebraic loops (sizes): "
                 f"{st.loop_sizes or 'none'}"]
        if st.problem:
            lines.append("problem: " + st.problem)
        return "\n".join(lines)

    # rendering -----------------------------------------------------------
    def _grouped(self):
        groups: dict[str, list] = {}
        for e in self._eqs:
            groups.setdefault(e.origin, []).append(e)
        return groups

    def to_text(self) -> str:
        c = self.counts()
        out = [f"model {self.flat.name}" + (f", component {self.component}"
                                             if self.component else "")
               + (f", mode {self.mode}" if self.mode else ""),
               "counts: " + ", ".join(f"{k} {v}" for k, v in c.items()),
               self.structure_text(), "", "equations:"]
        for origin, eqs in self._grouped().items():
            out.append(f"  [{origin}]")
            out += [f"    {e.text()}" for e in eqs]
        out += ["", "variables:"]
        for v in self.variables():
            val = "" if v.default is None else f" = {v.default}"
            out.append(f"  {v.name:<32} {v.kind:<10} [{v.unit}]{val}  {v.description}")
        out += ["", "connection sets:"]
        out += ["  " + ", ".join(s) for s in self.flat.connection_sets
                if not self.component or any(self.component in m for m in s)]
        return "\n".join(out)

    def to_latex(self) -> str:
        out = ["\\begin{align}"]
        rows = [f"{sp.latex(e.lhs)} &= {sp.latex(e.rhs)}" for e in self._eqs]
        out.append(" \\\\\n".join(rows))
        out.append("\\end{align}")
        return "\n".join(out)

    def to_markdown(self) -> str:
        out = [f"# {self.flat.name}", "", "| quantity | count |", "|---|---|"]
        out += [f"| {k} | {v} |" for k, v in self.counts().items()]
        out += ["", "```", self.structure_text(), "```", ""]
        for origin, eqs in self._grouped().items():
            out.append(f"## {origin}")
            out += [f"- ${e.latex()}$" for e in eqs]
            out.append("")
        out += ["## Variables", "", "| name | kind | unit | value | description |",
                "|---|---|---|---|---|"]
        out += [f"| `{v.name}` | {v.kind} | {v.unit} | {v.default} | {v.description} |"
                for v in self.variables()]
        return "\n".join(out)

    def render(self, fmt: str = "text") -> str:
        return {"text": self.to_text, "latex": self.to_latex,
                "markdown": self.to_markdown}[fmt]()

    def _repr_latex_(self):
        return "$$" + self.to_latex() + "$$"

    def _repr_markdown_(self):
        return self.to_markdown()

    def plot_incidence(self, path) -> None:
        """Incidence matrix (equations in BLT order x unknowns) as a PNG."""
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        import numpy as np

        st = self.flat.structure
        m = st.incidence_matrix()
        order = [i for b in st.blocks for i in b] or list(range(m.shape[0]))
        cols = [st.matching.get(i, i) for i in order]
        fig, ax = plt.subplots(figsize=(8, 8))
        ax.spy(m[np.ix_(order, cols)], markersize=2)
        ax.set_title(f"{self.flat.name}: incidence in BLT order ({m.shape[0]} equations)")
        ax.set_xlabel("unknowns (matched order)")
        ax.set_ylabel("equations (BLT order)")
        fig.savefig(path, dpi=100)
        plt.close(fig)


def inspect_model(model="paper_fchv", component: str | None = None,
                  mode: str | None = None) -> Report:
    """Inspection report of a model object, a vehicle name or a FlatSystem."""
    if isinstance(model, str):
        from . import vehicles

        model = vehicles.get(model)
    flat = model if isinstance(model, FlatSystem) else flatten(model, check=False)
    return Report(flat, component=component, mode=mode)
