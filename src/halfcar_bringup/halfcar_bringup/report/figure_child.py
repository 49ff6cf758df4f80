"""The sweep's figure process: started before the ``halfcar`` command loads its modules.

The child imports matplotlib (0.6-0.8 s of CPU) and waits for a request on stdin
(`sweep_figures.FigureProcess` asks it).  The console script starts it first of
all when its command line is a sweep that draws figures (`start_early`), so the
import runs on the core that the parent's own import and numba's start leave idle,
not on the cores the study's threads want.  This module imports nothing heavy:
it runs before numpy loads.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from typing import Sequence

CHILD = """
import json, os, signal, sys
signal.signal(signal.SIGINT, signal.SIG_IGN)   # the parent handles Ctrl-C and ends this
if hasattr(os, 'nice'):
    os.nice(10)   # matplotlib's import takes the cores the study leaves idle, not its own
from halfcar_bringup.report.sweep_figures import draw_split, warm_up
warm_up()
line = sys.stdin.readline()
if line:
    draw_split(json.loads(line))
sys.stdout.flush()
os._exit(0)   # the parent reads to the end of the pipe: not after matplotlib's teardown (0.2 s)
"""
"""The child's program: stdin closed without a request ends it, with nothing drawn."""

_early: subprocess.Popen | None = None


def child_env() -> dict:
    """The figure child's environment: one BLAS thread (numpy's OpenBLAS starts a pool when it
    loads), so the child is one thread when it forks; a fork copies only the forking thread."""
    return dict(os.environ, OPENBLAS_NUM_THREADS='1', OMP_NUM_THREADS='1')


def start() -> subprocess.Popen | None:
    """A new figure child, its pipes open; None if it cannot start (the parent draws)."""
    try:
        return subprocess.Popen([sys.executable, '-c', CHILD], stdin=subprocess.PIPE,
                                stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                                text=True, start_new_session=True, env=child_env())
    except OSError:
        return None


def draws_figures(argv: Sequence[str]) -> bool:
    """Whether the command line `argv` (without the program) is a sweep with figures.

    The command is the first word that is not an option, as `cli.main.entry` reads it; any
    abbreviation of ``--no-figures`` that argparse accepts counts, and so does ``--help``.
    """
    command = next((a for a in argv if not a.startswith('-')), None)
    if command != 'sweep':
        return False
    quiet = ('-h', '--help', '--no-figures')
    return not any(a in quiet or (len(a) > 5 and '--no-figures'.startswith(a)) for a in argv)


def start_early(argv: Sequence[str]) -> None:
    """Start the figure child now if `argv` is a sweep with figures (`draws_figures`)."""
    global _early
    if _early is None and draws_figures(argv):
        _early = start()


def take() -> subprocess.Popen | None:
    """The child `start_early` started, now the caller's; None if there is none."""
    global _early
    proc, _early = _early, None
    return proc


def end(proc: subprocess.Popen | None) -> None:
    """End `proc` and any fork of it (their own process group), and close its pipes."""
    if proc is None:
        return
    if proc.poll() is None:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except (AttributeError, OSError):
            proc.kill()
        proc.wait()
    for f in (proc.stdin, proc.stdout):
        if f is not None and not f.closed:
            f.close()


def discard() -> None:
    """End a child `start_early` started that nobody took (a sweep that failed to start, or
    whose command line did not ask for figures after all)."""
    end(take())
