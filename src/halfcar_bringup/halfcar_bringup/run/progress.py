"""Progress on stderr: a tqdm bar on a terminal, a plain line every few seconds otherwise.

CI logs and pipes get no carriage returns or escape codes, only whole lines;
a terminal gets a bar redrawn in place. `RunProgress` is a sink of the
embedded graph (``record`` / ``write_block``), `Counter` follows a count of
runs (``halfcar compare`` and ``halfcar sweep``).
"""

from __future__ import annotations

import os
import sys
import time


def is_terminal(stream) -> bool:
    """True when `stream` is an interactive terminal (and TERM is not 'dumb')."""
    try:
        return bool(stream.isatty()) and os.environ.get('TERM', '') != 'dumb'
    except (AttributeError, ValueError):
        return False


def _size(stream) -> dict:
    """tqdm's size arguments: follow the terminal, or 80 x 24 where it reports no size.

    A terminal of 0 rows (a bare pseudo-terminal) would make tqdm hide the bar.
    """
    try:
        size = os.get_terminal_size(stream.fileno())
    except (AttributeError, OSError, ValueError):
        return {'ncols': 80, 'nrows': 24}
    if size.columns > 0 and size.lines > 0:
        return {'dynamic_ncols': True}
    return {'ncols': size.columns or 80, 'nrows': size.lines or 24}


class Progress:
    """Progress towards `total` (in `unit`), labelled `label`.

    On a terminal a tqdm bar; otherwise one line ``label: 42 % (4.2/10 s)``
    at most every `period` seconds, and none at all for work that ends sooner.
    """

    def __init__(self, total: float, label: str, unit: str = '', stream=None,
                 period: float = 2.0, terminal: bool | None = None):
        self.total = float(total)
        self.label = label
        self.unit = unit
        self.stream = sys.stderr if stream is None else stream
        self.period = period
        self.done = 0.0
        self._bar = None
        self._next_line = time.monotonic() + period
        if is_terminal(self.stream) if terminal is None else terminal:
            from tqdm import tqdm

            self._bar = tqdm(total=self.total, desc=label, unit=unit, file=self.stream,
                             leave=True, mininterval=0.1, **_size(self.stream),
                             bar_format='{desc}: {percentage:3.0f}%|{bar}| {n:.4g}/{total:.4g}'
                                        '{unit} [{elapsed}<{remaining}]{postfix}')

    def update_to(self, done: float, note: str | None = None) -> None:
        """Set the work done so far (absolute, not an increment)."""
        self.done = float(done)
        if self._bar is not None:
            if note is not None:
                self._bar.set_postfix_str(note, refresh=False)
            self._bar.update(self.done - self._bar.n)
            return
        now = time.monotonic()
        if now >= self._next_line:
            self._next_line = now + self.period
            self._line()

    def _line(self) -> None:
        share = 100.0 * self.done / self.total if self.total else 100.0
        unit = f' {self.unit}' if self.unit else ''
        print(f'{self.label}: {share:3.0f} % ({self.done:.4g}/{self.total:.4g}{unit})',
              file=self.stream, flush=True)

    def close(self) -> None:
        """End the bar (idempotent)."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None

    def __enter__(self) -> 'Progress':
        return self

    def __exit__(self, *exc) -> bool:
        self.close()
        return False


class RunProgress(Progress):
    """A sink that shows the simulated time reached against the run's duration [s]."""

    keeps_blocks = False
    """no view of a block is kept (`graph.keeps_no_blocks`)"""

    def __init__(self, duration: float, label: str, **kwargs):
        super().__init__(duration, label, unit='s', **kwargs)
        self._dt = 0.0
        self._last: float | None = None

    def record(self, t: float, *rest) -> None:
        """One step at `t` [s]; the step counts as done up to t + dt."""
        if self._last is not None:
            self._dt = t - self._last
        self._last = t
        self.update_to(t + self._dt)

    def write_block(self, block) -> None:
        """A block of steps; the last one's time counts."""
        if len(block.t):
            if len(block.t) > 1:
                self._dt = float(block.t[1] - block.t[0])
            self.update_to(float(block.t[-1]) + self._dt)


class Counter(Progress):
    """A count of finished runs, as a callback ``(done, total, note=None)``."""

    def __init__(self, label: str, total: int = 0, unit: str = ' runs', **kwargs):
        super().__init__(total, label, unit=unit, **kwargs)

    def __call__(self, done: int, total: int, note: str | None = None) -> None:
        if total != self.total:
            self.total = float(total)
            if self._bar is not None:
                self._bar.total = self.total
                self._bar.refresh()
        if self._bar is None and (note is not None or done >= total):
            self.done = float(done)
            print(f'{self.label}: {done}/{total}' + (f': {note}' if note else ''),
                  file=self.stream, flush=True)
        else:
            self.update_to(done, note)
        if done >= total:
            self.close()
