"""Where a bag is written: a locked target, a temporary directory, a rename at the end.

A bag ``DIR/NAME`` is written into ``DIR/.NAME.partial-PID`` and renamed to
``DIR/NAME`` only when it is finalised, so the target is either the old bag
or the new one, never half of each. ``DIR/.NAME.lock`` (``fcntl.flock``,
held from before the first byte until after the rename) refuses a second
writer; an existing bag is replaced only with ``force``; a run that fails
removes its temporary directory and nothing else. A killed run (SIGKILL)
leaves its ``.NAME.partial-PID`` for ``halfcar recover``.
"""

from __future__ import annotations

import errno
import fcntl
import os
import shutil
from pathlib import Path

from halfcar_bags.messages import BagError

__all__ = ['BagExistsError', 'BagLockedError', 'BagTarget', 'check_target', 'partial_dirs']


class BagExistsError(BagError):
    """The target exists and ``force`` was not given."""


class BagLockedError(BagError):
    """Another writer holds the target's lock."""


def lock_path(target: Path) -> Path:
    """The lock file beside `target`."""
    return target.parent / f'.{target.name}.lock'


def partial_dirs(target: Path) -> list[Path]:
    """Temporary directories left beside `target` by killed writers, newest first."""
    target = Path(target)
    found = list(target.parent.glob(f'.{target.name}.partial-*'))
    return sorted(found, key=lambda p: p.stat().st_mtime, reverse=True)


def check_target(target, force: bool = False) -> Path:
    """Refuse `target` (one line) if it exists and `force` is false, or is not a directory path."""
    target = Path(target)
    if target.is_symlink() or (target.exists() and not target.is_dir()):
        raise BagExistsError(f'{target}: exists and is not a bag directory: refusing to '
                             'replace it')
    if target.exists() and not force:
        raise BagExistsError(f'{target}: a bag exists there: pass --force to replace it')
    return target


class BagTarget:
    """The lock and temporary directory of one bag being written (context manager)."""

    def __init__(self, target, force: bool = False):
        self.target = Path(target)
        self.force = force
        self.tmp: Path | None = None
        self._lock_fd: int | None = None

    def acquire(self) -> Path:
        """Lock the target, check it, create and return the temporary directory."""
        target = self.target
        check_target(target, self.force)
        try:
            target.parent.mkdir(parents=True, exist_ok=True)
            fd = os.open(lock_path(target), os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise BagError(f'{target}: cannot write there: {exc.strerror}') from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            os.close(fd)
            if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                raise BagLockedError(f'{target}: another run is writing this bag: '
                                     'refusing a second writer') from None
            raise BagError(f'{target}: cannot lock it: {exc.strerror}') from None
        self._lock_fd = fd
        try:
            check_target(target, self.force)  # again, under the lock
            tmp = target.parent / f'.{target.name}.partial-{os.getpid()}'
            if tmp.exists():
                shutil.rmtree(tmp)
            tmp.mkdir()
        except BaseException:
            self.release()
            raise
        self.tmp = tmp
        return tmp

    def commit(self) -> None:
        """Move the finished bag into place (replacing an old one only with force)."""
        tmp, target = self.tmp, self.target
        if tmp is None:
            return
        try:
            if target.exists() or target.is_symlink():
                check_target(target, self.force)
                old = target.parent / f'.{target.name}.old-{os.getpid()}'
                os.rename(target, old)
                try:
                    os.rename(tmp, target)
                except OSError:
                    os.rename(old, target)
                    raise
                shutil.rmtree(old, ignore_errors=True)
            else:
                os.rename(tmp, target)
            self.tmp = None
        except (OSError, BagError) as exc:
            why = exc.strerror if isinstance(exc, OSError) else str(exc).split(': ', 1)[-1]
            raise BagError(f'{target}: the finished bag could not be moved into place ({why}); '
                           f'it is kept at {tmp}') from None
        finally:
            self.release()

    def discard(self) -> None:
        """Remove the temporary directory (the run failed); the target stays as it was."""
        if self.tmp is not None:
            shutil.rmtree(self.tmp, ignore_errors=True)
            self.tmp = None
        self.release()

    def release(self) -> None:
        """Give up the lock (idempotent)."""
        if self._lock_fd is not None:
            os.close(self._lock_fd)
            self._lock_fd = None
