"""The ``halfcar`` console script's first module: what starts before the modules load.

A sweep that draws figures starts its figure process here, before numpy, numba and
the commands load (`report.figure_child`): matplotlib's import (0.6-0.8 s of CPU)
then runs beside this process's own import and numba's start, on the core they
leave idle, instead of during the study, whose threads want both cores.
"""

import sys

from halfcar_bringup.report import figure_child

figure_child.start_early(sys.argv[1:])

from halfcar_bringup.cli import main  # noqa: E402  (after the child has started)


def entry() -> None:
    """The console script: `cli.main.entry` (which ends a child no command took)."""
    main.entry()
