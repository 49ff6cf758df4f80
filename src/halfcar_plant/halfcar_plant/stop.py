"""SIGINT/SIGTERM as a flag that a loop checks between steps, never mid-step.

One family for every process of the project: the CLI's runs and studies, the
ROS nodes, ``halfcar_composed`` and ``halfcar_record``.  A signal's default
action (KeyboardInterrupt wherever Python happens to be, or death on SIGTERM)
could leave a step half done or a bag unclosed; the flag lets the loop end at
a step boundary and close what it holds.  The ROS processes init rclpy with
``SignalHandlerOptions.NO`` for the same reason: rclpy's own handlers shut the
context down at any point.  ROS-free (only the standard library).
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys

_PR_SET_PDEATHSIG = 1
"""prctl(2) option: the signal this process gets when its parent dies."""


def signal_status(signum: int) -> int:
    """Exit status of a process ended by signal `signum`, as a shell reports it."""
    return 128 + int(signum)


class StopFlag:
    """Turns SIGINT/SIGTERM into a clean end of the run (the bag is closed properly).

    A context manager: entering installs the handlers (also where the parent
    left SIGINT ignored, as a non-interactive shell does for a job started with
    ``&``), leaving restores the previous ones.  Calling it says whether a stop
    was asked.  `status` is the exit status the first signal calls for (130,
    143), 0 before one; `signal_name` its name ('SIGINT', 'SIGTERM') or None.
    """

    def __init__(self):
        self.stopped = False
        self.status = 0
        self.signal_name = None
        self._old = {}

    def __enter__(self):
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._old[sig] = signal.signal(sig, self._handle)
        return self

    def _handle(self, signum, frame):
        if not self.stopped:
            self.status = signal_status(signum)
            self.signal_name = signal.Signals(signum).name
        self.stopped = True

    def __call__(self) -> bool:
        return self.stopped

    def __exit__(self, *exc):
        for sig, handler in self._old.items():
            signal.signal(sig, handler)
        return False


def stop_with_parent() -> None:
    """Ask Linux for SIGTERM when the parent process dies (``PR_SET_PDEATHSIG``); elsewhere
    nothing.

    ``ros2 launch`` exits on SIGTERM without stopping its processes, and ``ros2 run`` does not
    pass signals on: with this request a node (and the recorder) then stops through its
    `StopFlag` as cleanly as on Ctrl-C.  The request lasts for the life of the process (a
    forked child does not inherit it).  Call it with a `StopFlag` entered: a parent already
    gone is a SIGTERM at once.
    """
    if not sys.platform.startswith('linux'):
        return
    parent = os.getppid()
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)
    except (OSError, AttributeError):
        return
    if os.getppid() != parent:        # the parent died before the request took effect
        os.kill(os.getpid(), signal.SIGTERM)
