"""Symbolic inspection of a model: equations, variables, structure and modes.

>>> import fchv_dae as fd
>>> rep = fd.inspect(fd.vehicles.paper_fchv())
>>> rep.flat.structure.index, "body.v" in rep.flat.states
(1, True)
"""

from __future__ import annotations

import sympy as sp

from .core import flatten
from .core.flatten import FlatSystem
from .errors import ParameterError


def path_latex(name: str) -> str:
    """LaTeX of a dotted quantity path: upright component path, sympy-style leaf.

    >>> path_latex("wheel_f.re"), path_latex("battery.e_chem")
    ('\\\\mathrm{wheel\\\\_f}.re', '\\\\mathrm{battery}.e_{chem}')
    """
    *comp, leaf = name.split(".")
    leaf_tex = sp.latex(sp.Symbol(leaf))
    if not comp:
        return leaf_tex
    return "".join(r"\mathrm{" + c.replace("_", r"\_") + "}." for c in comp) + leaf_tex


def _problem_lines(st) -> list[str]:
    """A broken model's diagnosis: the problem, the offending equations, the unknowns
    involved and the diagnosis's hints (its equations not repeated)."""
    lines = ["PROBLEM: " + st.problem.splitlines()[0]]
    if st.problem_equations:
        lines.append("offending equations:")
        lines += [f"  {e}" for e in st.problem_equations]
    if st.problem_variables:
        lines.append("unknowns involved: " + ", ".join(st.problem_variables))
    rest = st.problem.splitlines()[1:]
    hint = [r for r in rest if r.strip() and r.strip() not in
            {e.strip() for e in st.problem_equations}]
    while hint and hint[-1].rstrip().endswith(":"):  # a header whose list was shown
        hint.pop()
    return lines + hint


class Report:
    """Inspection report of a flattened model (text, LaTeX, Markdown)."""

    def __init__(self, flat: FlatSystem, component: str | None = None, mode: str | None = None):
        self.flat = flat
        self.component = component
        self.mode = mode
        self._eqs = list(flat.original_equations)
        if mode is not None:
            rep = self._mode_values(mode)
            self._eqs = [type(e)(sp.piecewise_fold(e.lhs.xreplace(rep)),
                                 sp.piecewise_fold(e.rhs.xreplace(rep)), e.origin)
                         for e in self._eqs]
        if component:
            self._check_component(component)
            self._eqs = [e for e in self._eqs if e.origin == component
                         or e.origin.startswith(component + ".")
                         or (e.origin.startswith("connect(") and component in e.origin)]

    def _mode_values(self, mode: str) -> dict:
        """``{discrete symbol: value}`` for the mode named ``mode`` (any case): the
        labels of the discrete declared with role ``"mode"`` (the controller's), or
        of every labelled discrete in a model that declares no such role."""
        info = self.flat.info
        labelled = {n: info[n].labels for n in self.flat.discretes
                    if info[n].labels and getattr(info[n], "role", "") == "mode"} or \
            {n: info[n].labels for n in self.flat.discretes if info[n].labels}
        rep = {}
        for n, labels in labelled.items():
            for value, label in labels.items():
                if str(label).lower() == str(mode).lower():
                    rep[sp.Symbol(n)] = value
        if not rep:
            import difflib

            known = [str(lab) for labels in labelled.values() for lab in labels.values()]
            if not known:
                raise ParameterError(f"--mode {mode}: model {self.flat.name} has no labelled "
                                     "modes; inspect it without --mode")
            close = difflib.get_close_matches(str(mode), known, n=1)
            raise ParameterError(f"unknown mode {mode!r}"
                                 + (f"; did you mean {close[0]}?" if close else "")
                                 + f" (modes: {', '.join(known)})")
        return rep

    def _check_component(self, component: str) -> None:
        paths = set(self.flat.component_paths)
        if component in paths:
            return
        import difflib

        close = difflib.get_close_matches(component, sorted(paths), n=3)
        top = sorted({p.split(".")[0] for p in paths if p})
        raise ParameterError(f"unknown component {component!r}"
                             + (f"; did you mean {', '.join(close)}?" if close else "")
                             + f" (components: {', '.join(top)})")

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
        """States, algebraics, aliases, equations, parameters, discretes, inputs, guards."""
        return self.flat.counts()

    def matching(self) -> list[tuple[str, str]]:
        """(equation, unknown it is solved for) of the maximum matching.

        Equations are those the solver sees, i.e. after alias elimination
        (text with their component in brackets).
        """
        st = self.flat.structure
        return [(str(self.flat.equations[i]), st.unknowns[k])
                for i, k in sorted(st.matching.items())]

    def blocks(self) -> list[dict]:
        """Block-lower-triangular order: per block, its unknowns and equations.

        A block with more than one equation is an algebraic loop (or a set of
        coupled derivatives) that is solved simultaneously.
        """
        st = self.flat.structure
        out = []
        for b in st.blocks:
            out.append({"size": len(b),
                        "unknowns": [st.unknowns[st.matching[i]] for i in b],
                        "equations": [str(self.flat.equations[i]) for i in b]})
        return out

    def structure_text(self, detail: bool = False) -> str:
        """Index, matching size, BLT summary; with ``detail`` the matching and
        every BLT block; for a broken model the diagnosis and offending equations."""
        st = self.flat.structure
        n_eq, n_unk = len(self.flat.equations), len(st.unknowns)
        square = "square" if n_eq == n_unk else "NOT square"
        lines = [f"equations {n_eq}, unknowns {n_unk} ({square}; after alias elimination)",
                 f"DAE index: {st.index if st.index is not None else 'undetermined'}",
                 f"matched equations: {len(st.matching)} of {n_eq}",
                 f"BLT blocks: {len(st.blocks)}; algebraic loops (sizes): "
                 f"{st.loop_sizes or 'none'}"]
        if getattr(st, "reduction", None) is not None:
            lines += st.reduction.text()
        unknown = sorted(n for n, v in self.flat.info.items() if v.unit == "")
        if unknown:
            lines.append("unit not declared (dimension not checked): " + ", ".join(unknown))
        if st.problem:
            lines += _problem_lines(st)
        if detail and st.blocks:
            lines += ["", "BLT order (block: unknowns <- equations):"]
            for k, b in enumerate(self.blocks()):
                tag = f"loop of {b['size']}" if b["size"] > 1 else "explicit"
                lines.append(f"  {k + 1:>3} [{tag}] " + ", ".join(b["unknowns"]))
                lines += [f"        {e}" for e in b["equations"]]
        elif detail and st.matching:
            lines += ["", "matching (equation -> unknown):"]
            lines += [f"  {u:<32} <- {e}" for e, u in self.matching()]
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
               self.structure_text(detail=True), "", "equations (as declared):"]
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

    def _latex_rows(self, names: str, comments: bool = True) -> list[str]:
        rows = []
        for origin, eqs in self._grouped().items():
            if comments:
                rows.append(f"% {origin}")
            for e in eqs:
                kw = {}
                if names == "path":
                    kw["symbol_names"] = {x: path_latex(x.name) for x in
                                          e.lhs.free_symbols | e.rhs.free_symbols}
                rows.append(f"{sp.latex(e.lhs, **kw)} &= {sp.latex(e.rhs, **kw)} \\\\")
        if rows and rows[-1].endswith(" \\\\"):
            rows[-1] = rows[-1][:-3]
        return rows

    def to_latex(self, env: str = "align", names: str = "sympy", comments: bool = True) -> str:
        """The equations as one LaTeX ``align`` (or ``aligned``) environment,
        a ``%`` comment naming the component before each group.

        ``names="sympy"`` typesets each symbol exactly as :func:`sympy.latex`
        does (``battery.e_{chem}``); ``names="path"`` sets the component path
        upright and only the variable's own name with subscripts
        (``\\mathrm{wheel\\_f}.re`` instead of sympy's ``wheel_{f.re}``).
        """
        if names not in ("sympy", "path"):
            raise ValueError(f"names={names!r}: use 'sympy' or 'path'")
        return "\n".join([f"\\begin{{{env}}}", *self._latex_rows(names, comments),
                          f"\\end{{{env}}}"])

    def to_markdown(self) -> str:
        out = [f"# {self.flat.name}", "", "| quantity | count |", "|---|---|"]
        out += [f"| {k} | {v} |" for k, v in self.counts().items()]
        out += ["", "```", self.structure_text(detail=False), "```", ""]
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
        """``text``, ``latex`` (component paths upright) or ``markdown``."""
        if fmt == "latex":
            return self.to_latex(names="path")
        if fmt not in ("text", "markdown"):
            raise ValueError(f"format {fmt!r}: use text, latex or markdown")
        return {"text": self.to_text, "markdown": self.to_markdown}[fmt]()

    def _repr_latex_(self):
        return "$$" + self.to_latex(env="aligned", names="path", comments=False) + "$$"

    def _repr_markdown_(self):
        return self.to_markdown()

    def plot_incidence(self, path=None, max_label: int = 48):
        """Incidence matrix (equations in BLT order x unknowns in matched order)
        with the equations' and unknowns' names; algebraic loops (BLT blocks of
        more than one equation) are boxed in red. Returns the matplotlib Figure
        and, with ``path``, also writes it there (atomically).

        Equations are labelled ``[component] text`` (cut to ``max_label``
        characters); a model that is not square shows its unmatched equations
        last and its unmatched unknowns on the right.
        """
        import numpy as np
        from matplotlib.figure import Figure
        from matplotlib.patches import Rectangle

        st = self.flat.structure
        eqs = self.flat.equations
        m = st.incidence_matrix()
        n_eq, n_unk = m.shape
        order = [i for b in st.blocks for i in b]
        order += [i for i in range(n_eq) if i not in set(order)]
        cols = [st.matching[i] for i in order if i in st.matching]
        cols += [k for k in range(n_unk) if k not in set(cols)]

        def short(text):
            return text if len(text) <= max_label else text[:max_label - 3] + "..."

        ylabels = [short(f"[{eqs[i].origin}] {eqs[i].text()}") for i in order]
        xlabels = [st.unknowns[k] for k in cols]
        size = max(6.0, 0.13 * max(n_eq, n_unk) + 3.5)
        fig = Figure(figsize=(size + 2.5, size + 1.5), layout="constrained")
        ax = fig.subplots()
        ax.spy(m[np.ix_(order, cols)], markersize=max(1.5, 120.0 / max(n_eq, n_unk, 1)),
               color="C0")
        ax.set_xticks(range(len(cols)), xlabels, rotation=90, fontsize=5)
        ax.set_yticks(range(len(order)), ylabels, fontsize=5)
        ax.tick_params(axis="x", top=True, labeltop=True, bottom=False, labelbottom=False)
        pos = 0
        n_loops = 0
        for b in st.blocks:
            if len(b) > 1:
                n_loops += 1
                ax.add_patch(Rectangle((pos - 0.5, pos - 0.5), len(b), len(b), fill=False,
                                       edgecolor="C3", lw=1.2))
                ax.annotate(f"loop of {len(b)}", (pos + len(b) - 0.5, pos - 0.5),
                            xytext=(4, 0), textcoords="offset points", color="C3",
                            fontsize=7, va="top")
            pos += len(b)
        loops = f"{n_loops} algebraic loop{'s' if n_loops != 1 else ''} (red)" if n_loops \
            else "no algebraic loop"
        ax.set_title(f"{self.flat.name}: incidence in BLT order, {n_eq} equations x "
                     f"{n_unk} unknowns; {loops}", fontsize=9)
        ax.set_xlabel("unknowns (matched order)")
        ax.set_ylabel("equations (BLT order)")
        if path is not None:
            from .plot import save_figure

            save_figure(fig, path, dpi=130)
        return fig


def inspect_model(model=None, component: str | None = None,
                  mode: str | None = None, controller: str | None = None) -> Report:
    """Inspection report of a model object, a vehicle name (with its ``controller``;
    default the registry's :data:`~fchv_dae.vehicles.DEFAULT`) or a FlatSystem."""
    if model is None or isinstance(model, str):
        from . import vehicles

        model = vehicles.get(model or vehicles.DEFAULT,
                             **({"controller": controller} if controller else {}))
    flat = model if isinstance(model, FlatSystem) else flatten(model, check=False)
    return Report(flat, component=component, mode=mode)
