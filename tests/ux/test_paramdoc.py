"""The generated parameter reference (issue #15, item 5): ``docs/parameters.md``
is exactly ``fchv params --format markdown``, and it cites no file outside the
repository."""

from pathlib import Path

from fchv_dae import cli

DOC = Path(__file__).resolve().parents[2] / "docs" / "parameters.md"


def test_docs_parameters_md_is_current(capsys):
    assert cli.main(["params", "--format", "markdown"]) == 0
    generated = capsys.readouterr().out
    assert DOC.read_text() == generated, (
        "docs/parameters.md is stale: regenerate it with "
        "`fchv params --format markdown > docs/parameters.md`")


def test_reference_lists_every_parameter_with_unit_and_bounds():
    import fchv_dae as fd

    text = DOC.read_text()
    rows = fd.vehicles.paper_fchv().parameter_table()
    assert all(f"| `{r['path']}` |" in text for r in rows)
    assert "| `stack.n_cells` | 117 | 1 | [1, 1000] |" in text
    assert "MODEL.md" not in text and "shared/" not in text
    assert "AP, the accelerator/decelerator pedal" in text  # spelled out once
