"""The standard streams of the ``halfcar`` command: closed or gone is /dev/null.

A stream closed at start (``>&-``, ``2>&-``) or whose reader goes away while the
command runs (``| head -1``, a closed terminal) is taken as "not wanted", as
``>/dev/null`` is: the command does its work and exits with the status of that
work (a successful run exits 0, its bag written); what it would have written to
that stream is dropped, and never lands on the other one.  Standard library only:
`closed_to_null` runs before anything else of the project loads.
"""

from __future__ import annotations

import os
import sys

_NAMES = ((0, 'stdin'), (1, 'stdout'), (2, 'stderr'))


def _null_onto(fd: int) -> None:
    """Open /dev/null as descriptor `fd` (in place of what it was, if anything)."""
    null = os.open(os.devnull, os.O_RDONLY if fd == 0 else os.O_WRONLY)
    if null != fd:
        os.dup2(null, fd)
        os.close(null)


def closed_to_null() -> None:
    """Descriptors 0, 1 and 2 closed at start become /dev/null, and so do Python's streams.

    The descriptor is filled first, so that no file opened later (a bag) gets number 1
    or 2, and with it whatever a library or a child process writes there; then Python's
    stream, which it left None.
    """
    for fd, name in _NAMES:
        try:
            os.fstat(fd)
        except OSError:
            _null_onto(fd)
        if getattr(sys, name) is None:
            setattr(sys, name, open(fd, 'r' if fd == 0 else 'w', encoding='utf-8',
                                    errors='backslashreplace', closefd=False))


class Outlives:
    """`stream` (sys.stdout or sys.stderr) that outlives its reader.

    A write or flush that meets a broken pipe puts /dev/null under the stream's
    descriptor (what was buffered goes there too) and carries on; any other error (a
    full disk under a redirected stdout) is raised as before.  Everything else is the
    stream's own.
    """

    def __init__(self, stream):
        self._stream = stream
        self.gone = False
        """True once the reader went away"""

    def _lost(self) -> None:
        self.gone = True
        try:
            _null_onto(self._stream.fileno())
        except (OSError, ValueError, AttributeError):  # no descriptor: drop what is written
            self._stream = open(os.devnull, 'w', encoding='utf-8')

    def write(self, text: str) -> int:
        try:
            return self._stream.write(text)
        except BrokenPipeError:
            self._lost()
            return len(text)

    def flush(self) -> None:
        try:
            self._stream.flush()
        except BrokenPipeError:
            self._lost()
            self._stream.flush()

    def __getattr__(self, name):
        return getattr(self._stream, name)


def outlive_readers() -> None:
    """sys.stdout and sys.stderr as `Outlives` (the console script, `cli.main.entry`)."""
    for name in ('stdout', 'stderr'):
        stream = getattr(sys, name)
        if not isinstance(stream, Outlives):
            setattr(sys, name, Outlives(stream))
