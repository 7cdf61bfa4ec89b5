"""The incidence plot names its equations and unknowns and marks the algebraic
loops (issue #15, item 8)."""

from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

import fchv_dae as fd


def test_incidence_plot_names_and_loops(tmp_path):
    rep = fd.inspect(fd.vehicles.paper_fchv())
    fig = rep.plot_incidence(path=tmp_path / "inc.png")
    assert isinstance(fig, Figure) and (tmp_path / "inc.png").read_bytes()[:4] == b"\x89PNG"
    (ax,) = fig.axes
    rows = [t.get_text() for t in ax.get_yticklabels()]
    cols = [t.get_text() for t in ax.get_xticklabels()]
    n_eq = rep.counts()["equations"]
    assert len(rows) == n_eq and len(cols) == n_eq
    assert any(r.startswith("[battery] ") for r in rows)
    assert {"battery.i", "battery.v", "stack.i", "stack.v"} <= set(cols)
    boxes = [p for p in ax.patches if isinstance(p, Rectangle)]
    loops = [b for b in rep.blocks() if b["size"] > 1]
    assert len(boxes) == len(loops) == 2
    assert all(b.get_width() == 2 for b in boxes)
    assert "2 algebraic loops" in ax.get_title()
