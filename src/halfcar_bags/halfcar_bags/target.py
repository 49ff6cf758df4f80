"""Where a bag is written: a locked target, a temporary directory, a rename at the end.

A bag ``DIR/NAME`` is written into ``DIR/.NAME.partial-PID`` and renamed to
``DIR/NAME`` only when it is finalised, so the target is either the old bag
or the new one, never half of each. ``DIR/.NAME.lock`` (``fcntl.flock``,
held from before the first byte until after the rename, removed by its
holder before it lets go) refuses a second writer; an existing bag is
replaced only with ``force``, and only a bag: a directory holding its
metadata.yaml, the .mcap files that metadata.yaml lists and at most the
Foxglove layout we write beside them (`replaceable`). Anything else at
``DIR/NAME`` is refused, force or not, with one line naming what is there;
the old bag's files are removed by name, never a tree. A run that fails
removes its temporary directory and nothing else. A killed run (SIGKILL)
leaves its ``.NAME.partial-PID`` for ``halfcar recover``.
"""

from __future__ import annotations

import errno
import fcntl
import os
import shutil
import warnings
from pathlib import Path

import yaml

from halfcar_bags.messages import BagError

__all__ = ['BagExistsError', 'BagLockedError', 'BagTarget', 'BagWriteError', 'LAYOUT_NAME',
           'check_target', 'partial_dirs', 'replaceable']

LAYOUT_NAME = 'foxglove_layout.json'
"""The Foxglove layout halfcar writes into every bag directory (`report.foxglove`)."""

_METADATA_LIMIT = 1 << 20
"""A metadata.yaml larger than this [bytes] is not one of a bag."""


class BagExistsError(BagError):
    """The target exists and ``force`` was not given, or it is not a bag."""


class BagLockedError(BagError):
    """Another writer holds the target's lock."""


class BagWriteError(BagError):
    """Writing failed once the bag had begun (a full disk, a vanished directory): a failed run."""


def lock_path(target: Path) -> Path:
    """The lock file beside `target`."""
    return target.parent / f'.{target.name}.lock'


def partial_dirs(target: Path) -> list[Path]:
    """Temporary directories left beside `target` by killed writers, newest first."""
    target = Path(target)
    found = list(target.parent.glob(f'.{target.name}.partial-*'))
    return sorted(found, key=lambda p: p.stat().st_mtime, reverse=True)


def _listed_files(meta: Path) -> list[str] | None:
    """The file names metadata.yaml lists, or None if it is not a rosbag2 bag's."""
    try:
        if meta.stat().st_size > _METADATA_LIMIT:
            return None
        info = yaml.safe_load(meta.read_text(encoding='utf-8'))
        names = info['rosbag2_bagfile_information']['relative_file_paths']
    except (OSError, UnicodeDecodeError, yaml.YAMLError, KeyError, TypeError):
        return None
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        return None
    return names


def replaceable(target) -> tuple[list[str] | None, str]:
    """The names `force` may remove at `target`, or None and what is there instead.

    A bag is a directory of regular files: metadata.yaml (rosbag2's, readable),
    the .mcap files it lists and at most `LAYOUT_NAME`; an empty directory holds
    nothing to lose. Anything else (a file, a link, a folder of the user's, a
    file the bag does not own) is named in the second item.
    """
    target = Path(target)
    if target.is_symlink():
        return None, 'a symbolic link'
    if not target.is_dir():
        return None, 'a file'
    try:
        entries = sorted(target.iterdir())
    except OSError as exc:
        return None, f'a folder that cannot be read ({exc.strerror})'
    if not entries:
        return [], 'an empty folder'
    folders = [e.name + '/' for e in entries if e.is_dir() or e.is_symlink()]
    if folders:
        kind = 'a folder' if len(folders) == 1 else f'{len(folders)} folders'
        return None, f'holds {", ".join(folders[:3])} ({kind})'
    names = [e.name for e in entries]
    listed = _listed_files(target / 'metadata.yaml') if 'metadata.yaml' in names else None
    if listed is None:
        why = 'no metadata.yaml' if 'metadata.yaml' not in names else \
            'a metadata.yaml that is not a rosbag2 bag\'s'
        return None, f'{why} (holds {", ".join(names[:3])})'
    own = {'metadata.yaml', LAYOUT_NAME, *(n for n in listed if n.endswith('.mcap'))}
    others = [n for n in names if n not in own or not (target / n).is_file()]
    if others:
        return None, f'holds {", ".join(others[:3])}, which the bag does not own'
    return names, 'a bag'


def check_target(target, force: bool = False) -> Path:
    """Refuse `target` (one line) if it exists and `force` is false, or is not a bag."""
    return _check(Path(target), force)[0]


def _check(target: Path, force: bool) -> tuple[Path, list[str] | None]:
    """`target` and the names `force` may remove there (None: nothing is there)."""
    if not (target.exists() or target.is_symlink()):
        return target, None
    names, what = replaceable(target)
    if names is None:
        raise BagExistsError(f'{target}: exists and is not a bag directory ({what}): refusing '
                             'to replace it, even with --force; move it or choose another --out')
    if not force:
        raise BagExistsError(f'{target}: {what} exists there: pass --force to replace it')
    return target, names


def open_lock_file(path: Path) -> int:
    """Open (creating) the lock file `path`."""
    return os.open(path, os.O_RDWR | os.O_CREAT, 0o644)


def _lock(target: Path) -> int:
    """A descriptor holding the flock of `target`'s lock file, the one at its path.

    The holder removes the file before it lets go; a writer that opened the file
    before that removal and locked it after holds a lock on nothing, so it checks
    that the file it locked is still the one at the path, and else tries again.
    """
    path = lock_path(target)
    for _ in range(100):
        fd = open_lock_file(path)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            os.close(fd)
            if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                raise BagLockedError(f'{target}: another run is writing this bag: '
                                     'refusing a second writer') from None
            raise BagError(f'{target}: cannot lock it: {exc.strerror}') from None
        try:
            mine, there = os.fstat(fd), os.stat(path)
            if (mine.st_dev, mine.st_ino) == (there.st_dev, there.st_ino):
                return fd
        except FileNotFoundError:
            pass
        os.close(fd)
    raise BagError(f'{target}: cannot lock it: its lock file {path.name} keeps being replaced')


def _fresh(parent: Path, stem: str) -> Path:
    """``parent/stem``, or ``stem-2``, ``stem-3``... if that name is taken."""
    path, n = parent / stem, 1
    while path.exists() or path.is_symlink():
        n += 1
        path = parent / f'{stem}-{n}'
    return path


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
            self._lock_fd = _lock(target)
        except OSError as exc:
            raise BagError(f'{target}: cannot write there: {exc.strerror}') from None
        try:
            check_target(target, self.force)  # again, under the lock
            # a killed run's partial bag with this PID is kept for recover: a new name
            tmp = _fresh(target.parent, f'.{target.name}.partial-{os.getpid()}')
            tmp.mkdir()
        except OSError as exc:
            self.release()
            raise BagError(f'{target}: cannot write there: {exc.strerror}') from None
        except BaseException:
            self.release()
            raise
        self.tmp = tmp
        return tmp

    def commit(self) -> None:
        """Move the finished bag into place (replacing an old bag only with force)."""
        tmp, target = self.tmp, self.target
        if tmp is None:
            return
        try:
            _, names = _check(target, self.force)
            if names is not None:
                old = _fresh(target.parent, f'.{target.name}.old-{os.getpid()}')
                os.rename(target, old)
                try:
                    os.rename(tmp, target)
                except OSError:
                    os.rename(old, target)
                    raise
                _remove_old(old, names)
            else:
                os.rename(tmp, target)
            self.tmp = None
        except (OSError, BagError) as exc:
            why = exc.strerror if isinstance(exc, OSError) else str(exc).split(': ', 1)[-1]
            raise BagWriteError(f'{target}: the finished bag could not be moved into place '
                                f'({why}); it is kept at {tmp}') from None
        finally:
            self.release()

    def discard(self) -> None:
        """Remove the temporary directory (the run failed); the target stays as it was."""
        if self.tmp is not None:
            shutil.rmtree(self.tmp, ignore_errors=True)
            self.tmp = None
        self.release()

    def release(self) -> None:
        """Remove the lock file and give up the lock (idempotent)."""
        if self._lock_fd is not None:
            try:
                os.unlink(lock_path(self.target))  # while still holding it: see `_lock`
            except OSError:
                pass
            os.close(self._lock_fd)
            self._lock_fd = None


def _remove_old(old: Path, names: list[str]) -> None:
    """Remove the replaced bag's files, by the names checked, then its empty directory."""
    try:
        for name in names:
            (old / name).unlink(missing_ok=True)
        old.rmdir()
    except OSError as exc:  # something new appeared in it: keep it
        warnings.warn(f'{old}: the replaced bag was kept ({exc.strerror}); remove it by hand',
                      stacklevel=3)
