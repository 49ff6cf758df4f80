"""The ``halfcar`` command line: parsing (`main`) and commands (`commands`) only.

Importing the package guards the loading of the modules behind it: SIGINT
while they load is remembered and acted on by `end_of_loading` (the last
line of `main`), and the collector stays off until then.  It is the first
module of the CLI that Python reaches, so the guard starts as early as it can.
"""

import gc
import os
import signal
import sys

# One BLAS thread: the core's arrays are small, and OpenBLAS's idle worker threads spin
# on the other core after each call (numpy's and scipy's each: 0.3 s of CPU in a 2 s run,
# taken from the bag compressor's core).  Set before numpy loads; a user's value wins.
os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')
# No collections while the modules load (~15 % of the loading time); `end_of_loading`
# freezes what loaded out of the collector's sight.
gc.disable()


def _sigint_while_loading(signum, frame):
    """SIGINT while the modules load: remembered and acted on once they have loaded.

    Raising here would surface inside importlib's or numpy's own frames (a traceback, or
    an ImportError); a flag cannot.
    """
    _sigint_while_loading.seen = True


_sigint_while_loading.seen = False
try:
    _previous_sigint = signal.signal(signal.SIGINT, _sigint_while_loading)
except ValueError:  # not the main thread: nothing to guard
    _previous_sigint = None

# A standard stream closed at start becomes /dev/null (`streams.closed_to_null`) before
# anything else opens a file, and before `end_of_loading` may write to stderr.
from halfcar_bringup.cli.streams import closed_to_null  # noqa: E402

closed_to_null()


def end_of_loading() -> None:
    """Give SIGINT back its handler; one that came while loading ends the program now.

    The collector comes back on, with the loaded modules' objects frozen (``gc.freeze``):
    later collections do not walk them again.
    """
    gc.freeze()
    gc.enable()
    if _previous_sigint is not None:
        signal.signal(signal.SIGINT, _previous_sigint)
    if _sigint_while_loading.seen:
        sys.stderr.write('halfcar: interrupted\n')
        raise SystemExit(130)


