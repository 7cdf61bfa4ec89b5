"""Sources cited in user-facing text are the paper or a stated choice."""


def test_no_text_cites_a_file_users_do_not_have():
    # users get the package, not the project's internal spec: sources are the
    # paper's figures/tables or "choice: reason"
    import re
    from pathlib import Path

    import fchv_dae

    root = Path(fchv_dae.__file__).parent
    bad = [f"{p.relative_to(root)}:{k + 1}" for p in root.rglob("*.py")
           for k, line in enumerate(p.read_text().splitlines())
           if re.search(r"MODEL\.md|shared/spec|\bspec (sec|section)\b", line)]
    assert not bad, bad
