"""An interrupted study's archive says it is unfinished (issue #29 item 7); the
finished study's says complete, and `study show` tells the difference."""

import pytest

from fchv_dae import study
from fchv_dae.errors import StudyInterrupted
from fchv_dae.study.store import COMPLETE, STATUS

from .fakes import bowl

TOML = '''
[study]
name = "status"
vehicle = "paper_fchv"
cycles = ["ECE15"]
[variables]
"hcu.p_threshold" = { min = 2000.0, max = 10000.0 }
[objective]
minimize = "h2_consumed_g"
[design]
points = 4
seed = 1
'''


class _StopAfter:
    def __init__(self, n):
        self.n = n

    def __call__(self, *args):
        self.n -= 1
        if self.n < 0:
            raise KeyboardInterrupt
        return bowl(*args)


def test_an_interrupted_archive_is_marked_unfinished(tmp_path):
    spec, out = study.Study.from_text(TOML), tmp_path / "a.nc"
    with pytest.raises(StudyInterrupted):
        study.run_study(spec, out, evaluate=_StopAfter(3))
    ds = study.load(out)
    assert ds.sizes["eval"] == 3 and ds.attrs[STATUS].startswith("unfinished")
    assert "status: unfinished" in study.summary_text(ds).splitlines()[1]
    # resumed to the end: complete, and show says nothing more
    done = study.run_study(spec, out, evaluate=bowl)
    assert done.attrs[STATUS] == COMPLETE == study.load(out).attrs[STATUS]
    assert "status:" not in study.summary_text(study.load(out))
    # resumed again with nothing to do: the archive is not rewritten
    before = out.stat().st_mtime_ns
    study.run_study(spec, out, evaluate=bowl)
    assert out.stat().st_mtime_ns == before
