"""``python -m skeleton_exudyn.cli``: the ``skeleton`` command."""

import sys

from skeleton_exudyn.cli import run

sys.exit(run())
