"""``python -m fchv_dae.cli``: the ``fchv`` command."""

from . import run

run()
