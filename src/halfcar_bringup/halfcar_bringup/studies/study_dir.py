"""A study's directory: one writer at a time (`StudyLock`) and what the study is (``study.json``).

A sweep or a comparison holds an exclusive lock on ``OUT/.halfcar.lock``
from before it looks at OUT until it has written its last file, so a second
one started into the same OUT (at the same instant too) is refused, never
mixed in. The lock is a ``flock(2)`` on that file: it goes with the process
(a killed study leaves no stale lock, only the file). The holder removes the
file before it lets go, as a bag's lock (`halfcar_bags.target`): a study that
locked a file just removed sees that it is not the one at the path and
tries again, so two studies never both hold the lock.

``results.csv`` is written row by row (`ResultsFile`). ``study.json`` holds
every input that changes a row of it (controllers, road, grid, seeds,
duration, --params/--set), so ``--resume`` of a different study is refused
naming the difference.
"""

from __future__ import annotations

import csv
import fcntl
import itertools
import json
import math
import os
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

LOCK = '.halfcar.lock'
RESULTS = 'results.csv'
STUDY = 'study.json'
IDENTITY_VERSION = 1


class StudyDirError(ValueError):
    """A study directory that cannot be used as asked (one line for the user)."""


class StudyLock:
    """The exclusive lock of study directory `out` (made if missing), held while entered."""

    def __init__(self, out: Path, what: str):
        self.out = Path(out)
        self.what = what
        self._file = None

    def __enter__(self) -> 'StudyLock':
        self.out.mkdir(parents=True, exist_ok=True)
        path = self.out / LOCK
        for _ in range(100):
            f = open(path, 'a+', encoding='utf-8')
            try:
                fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                f.seek(0)
                holder = f.read().strip() or 'another process'
                f.close()
                raise StudyDirError(f'--out {self.out}: another halfcar study is writing there '
                                    f'({holder}): wait for it to end, or choose another --out'
                                    ) from None
            except OSError as err:
                f.close()
                raise StudyDirError(f'--out {self.out}: cannot lock it ({err.strerror})'
                                    ) from None
            try:   # the holder before us removed the file it locked: lock the one there now
                mine, there = os.fstat(f.fileno()), os.stat(path)
                if (mine.st_dev, mine.st_ino) == (there.st_dev, there.st_ino):
                    break
            except FileNotFoundError:
                pass
            f.close()
        else:
            raise StudyDirError(f'--out {self.out}: cannot lock it: its {LOCK} keeps being '
                                'replaced')
        f.seek(0)
        f.truncate()
        f.write(f'halfcar {self.what}, pid {os.getpid()}')
        f.flush()
        self._file = f
        return self

    def __exit__(self, *exc) -> bool:
        if self._file is not None:
            try:
                os.unlink(self.out / LOCK)   # while still holding it: see __enter__
            except OSError:
                pass
            self._file.close()   # closing releases the flock
            self._file = None
        return False


def check_identity(out: Path, identity: Mapping[str, Any], resume: bool,
                   results_exist: bool) -> None:
    """Refuse to write this study into `out` if another study is there; else record it.

    Without `resume`, an `out` holding a study (its study.json or results.csv) is refused;
    with it, the stored identity must equal `identity`, or the first difference is named.
    """
    path = Path(out) / STUDY
    if not resume:
        if results_exist or path.exists():
            raise StudyDirError(f'{out} holds a study: pass --resume to complete it, '
                                'or choose another --out')
    elif path.exists():
        try:
            stored = json.loads(path.read_text(encoding='utf-8'))
        except (OSError, ValueError) as err:
            raise StudyDirError(f'{path}: unreadable ({err}): cannot check it is this study; '
                                'choose another --out') from None
        difference = _difference(stored, identity)
        if difference:
            raise StudyDirError(f'--resume: {out} is a different study ({difference}): run '
                                'the command that made it, or choose another --out')
        return
    elif results_exist:
        raise StudyDirError(f'--resume: {out} has results.csv but no {STUDY} (written by an '
                            'older halfcar): cannot check it is this study; choose another '
                            '--out')
    tmp = path.with_name(STUDY + '.tmp')
    tmp.write_text(json.dumps(dict(identity), indent=2) + '\n', encoding='utf-8')
    os.replace(tmp, path)


def check_outputs_free(out: Path, names: Sequence[str]) -> None:
    """Refuse an `out` where a study that has not yet written its study.json would write over
    files it did not make (a user's report.html, say); a study's own directory passes (its
    identity is checked by `check_identity`)."""
    out = Path(out)
    if (out / STUDY).exists():
        return
    taken = [n for n in names if (out / n).exists()]
    if taken:
        raise StudyDirError(f'--out {out}: holds {", ".join(taken)}, not written by a halfcar '
                            'study: this one would replace it; choose another --out')


def _difference(stored: Mapping[str, Any], now: Mapping[str, Any]) -> str | None:
    """The first input in which `stored` and `now` differ, as words, or None."""
    for key in now:
        a, b = stored.get(key), now[key]
        if a == b:
            continue
        if isinstance(a, dict) and isinstance(b, dict):
            for name in sorted({*a, *b}):
                if a.get(name) != b.get(name):
                    return (f'its {key} {name} is {_text(a.get(name))}, '
                            f'this command\'s {_text(b.get(name))}')
        return f'its {key} is {_text(a)}, this command\'s {_text(b)}'
    return None


def _text(v: Any) -> str:
    if v is None:
        return 'not given'
    if isinstance(v, list):
        return ','.join(_text(x) for x in v)
    return str(v)


# -- results.csv -------------------------------------------------------------------------------

class ResultsFile:
    """results.csv written row by row: header first, each row flushed as it comes."""

    def __init__(self, path: Path, key_columns: Sequence[str]):
        self.path = path
        self.key_columns = list(key_columns)
        self.header: list[str] | None = None
        self.done: dict[tuple[str, ...], dict[str, str]] = {}
        self._lines: dict[tuple[str, ...], list[str]] = {}   # done's lines for this header

    def load(self) -> None:
        """Read the finished rows of an earlier, interrupted study (``--resume``)."""
        if not self.path.exists():
            return
        text = self.path.read_text()
        if text and not text.endswith('\n'):   # a row cut by a kill: drop it
            text = text[:text.rfind('\n') + 1]
            self.path.write_text(text)
        reader = csv.DictReader(text.splitlines())
        if reader.fieldnames is None:
            return
        if list(reader.fieldnames[:len(self.key_columns)]) != self.key_columns:
            raise StudyDirError(f'{self.path}: its columns are not those of this study '
                             f'({", ".join(self.key_columns)}): use another --out')
        self.header = list(reader.fieldnames)
        for row in reader:
            self.done[tuple(row[c] for c in self.key_columns)] = row

    def append(self, rows: Sequence[Mapping[str, Any]]) -> None:
        """Append `rows`, writing the header with the first row of a new file.

        A row with a column the header lacks (a suite's cases differ in their windows: a
        bump's settling times, a sine's ``ss_`` keys) widens the header: the file is
        rewritten with it first (atomically), so no value is ever dropped.
        """
        if self.header is None:
            metric_names = [k for k in rows[0] if k not in self.key_columns and k != 'status']
            self.header = [*self.key_columns, 'status', *metric_names]
            with self.path.open('w', newline='') as f:
                csv.writer(f).writerow(self.header)
        known = set(self.header)
        new = ([] if all(known.issuperset(r) for r in rows) else   # the common case, at C speed
               [k for k in dict.fromkeys(k for r in rows for k in r) if k not in known])
        if new:
            self.header += new
            self._lines.clear()
            self.rewrite_in_order(list(self.done))
        with self.path.open('a', newline='') as f:
            w = csv.writer(f)
            for row in rows:
                text = {k: repr(v) if type(v) is float else _cell(v)   # most cells: floats
                        for k, v in row.items()}
                line = _line(text, self.header)
                w.writerow(line)
                key = tuple(text[c] for c in self.key_columns)
                self.done[key] = text
                self._lines[key] = line   # the study-order rewrite writes it again as it is
            f.flush()
            os.fsync(f.fileno())

    def rewrite_in_order(self, keys: Iterable[tuple[str, ...]]) -> None:
        """Rewrite the file with its rows in study order (atomically)."""
        tmp = self.path.with_suffix('.csv.tmp')
        try:
            with tmp.open('w', newline='') as f:
                w = csv.writer(f)
                w.writerow(self.header)
                lines = self._lines
                w.writerows(lines[k] if k in lines else _line(self.done[k], self.header)
                            for k in keys)
            os.replace(tmp, self.path)
        except BaseException:  # a full disk: the old file stands, no half copy beside it
            tmp.unlink(missing_ok=True)
            raise


def _line(text: Mapping[str, str], header: Sequence[str]) -> list[str]:
    """A row's cells in `header` order, '' where it has none (`csv.DictWriter`'s line with
    ``restval=''`` and ``extrasaction='ignore'``, without its per-row checks)."""
    return list(map(text.get, header, itertools.repeat('', len(header))))


def _cell(v: Any) -> str:
    if type(v) is float:   # the common case: repr is 'nan', 'inf', '-inf' for those too
        return repr(v)
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ('nan' if math.isnan(v) else repr(v))
    return str(v)
