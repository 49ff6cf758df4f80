"""What a study shows: ``summary.md`` and ``figures/`` from its ``results.csv``."""

from __future__ import annotations

import csv
import io
import json
import math
import os
import subprocess
import sys
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from halfcar_bringup.report import figure_child

COMFORT = ('heave_acc_rms_mps2', 'heave_acc_peak_mps2', 'heave_acc_wk_rms_mps2',
           'pitch_acc_rms_radps2', 'pitch_acc_peak_radps2', 'pitch_rate_peak_degps')
"""Ride comfort metrics: lower is better."""

SAFETY = ('deflection_ratio_front', 'deflection_ratio_rear', 'tyre_load_ratio_front',
          'tyre_load_ratio_rear', 'force_ratio', 'force_saturated_share')
"""Limit margins (1 = at the limit): lower is better."""


def read_results(path: Path) -> list[dict[str, str]]:
    """The rows of a results.csv."""
    with path.open(newline='') as f:
        return list(csv.DictReader(f))


def _values(rows: Sequence[Mapping[str, str]], key: str) -> np.ndarray:
    out = []
    for r in rows:
        try:
            out.append(float(r.get(key, '')))
        except ValueError:
            continue
    v = np.asarray(out, dtype=float)
    return v[np.isfinite(v)]


def summarise(rows: Sequence[Mapping[str, str]]) -> dict[str, dict]:
    """Per controller: runs, status counts and median / p95 / worst of each metric."""
    out: dict[str, dict] = {}
    for ctrl in dict.fromkeys(r['controller'] for r in rows):
        mine = [r for r in rows if r['controller'] == ctrl]
        ok = [r for r in mine if not r['status'].startswith(('failed', 'nonfinite'))]
        stats = {}
        for key in COMFORT + SAFETY:
            v = _values(ok, key)
            stats[key] = ((float(np.median(v)), float(np.percentile(v, 95)), float(v.max()))
                          if v.size else (math.nan,) * 3)
        out[ctrl] = {
            'runs': len(mine),
            'limit': sum(r['status'].startswith('limit') for r in mine),
            'nonfinite': sum(r['status'].startswith('nonfinite') for r in mine),
            'failed': sum(r['status'].startswith('failed') for r in mine),
            'stats': stats,
        }
    return out


def _fmt(v: float) -> str:
    return '–' if not math.isfinite(v) else f'{v:.4g}'


def summary_markdown(rows: Sequence[Mapping[str, str]], title: str, command: str = '') -> str:
    """summary.md: one table of comfort and one of safety, per controller."""
    s = summarise(rows)
    lines = [f'# {title}', '']
    if command:
        lines += ['```', command, '```', '']
    lines += ['| controller | runs | breaking a limit | non-finite | failed |',
              '|---|---|---|---|---|']
    for c, d in s.items():
        lines.append(f'| {c} | {d["runs"]} | {d["limit"]} | {d["nonfinite"]} | {d["failed"]} |')
    lines.append('')
    for caption, keys in (('Comfort', COMFORT), ('Safety (1 = at the limit)', SAFETY)):
        lines += [f'## {caption}: median / p95 / worst over the runs', '',
                  '| metric | ' + ' | '.join(s) + ' |', '|---|' + '---|' * len(s)]
        for k in keys:
            cells = [' / '.join(_fmt(x) for x in d['stats'][k]) for d in s.values()]
            lines.append(f'| {k} | ' + ' | '.join(cells) + ' |')
        lines.append('')
    lines.append('"breaking a limit": suspension travel beyond its limit or a tyre lifting off '
                 '(dynamic load above the static one) somewhere in the run.')
    return '\n'.join(lines) + '\n'


def _pyplot():
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    return plt


def warm_up() -> None:
    """Draw one small box plot, to nothing kept: the first figure a process draws loads the
    fonts, the PNG writer and matplotlib's caches (~0.1 s more than the next, measured), and
    the figure child's forks inherit them when it is done before they fork."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(2, 2))
    ax.boxplot([[0.0, 1.0, 2.0, 9.0]])
    ax.set_xticks([1], ['x'])
    ax.set_title('x', fontsize=10, y=1.0)
    ax.grid(True, alpha=0.3)
    fig.savefig(io.BytesIO(), format='png', dpi=50)
    plt.close(fig)


FIGURES = ('comfort', 'safety', 'tyre_map')
"""The figures of a study, in the order `write_figures` returns them."""


def write_figures(rows: Sequence[Mapping[str, str]], out: Path,
                  parts: Sequence[str] = FIGURES) -> list[Path]:
    """The distribution of every metric per controller (a box per controller, one panel per
    metric: one figure for comfort, one for safety); the worst tyre load over M x m_t per
    controller when both masses are gridded. `parts`: which of `FIGURES` to draw."""
    plt = _pyplot()
    out.mkdir(parents=True, exist_ok=True)
    ctrls = list(dict.fromkeys(r['controller'] for r in rows))
    by_ctrl = {c: [r for r in rows if r['controller'] == c] for c in ctrls}
    written = []
    for name, keys in (('comfort', COMFORT), ('safety', SAFETY)):
        if name not in parts:
            continue
        fig, axes = plt.subplots(2, 3, figsize=(13, 6.4), squeeze=False)
        for ax, key in zip(axes.flat, keys):
            data = [_values(by_ctrl[c], key) for c in ctrls]
            ax.boxplot([d if d.size else [math.nan] for d in data], showfliers=True)
            ax.set_xticks(range(1, len(ctrls) + 1), ctrls)
            # y given, matplotlib does not measure the tick labels to place the title: the
            # same pixels (no ticks on top), ~10 % less drawing
            ax.set_title(key, fontsize=10, y=1.0)
            ax.grid(True, alpha=0.3)
        fig.subplots_adjust(left=0.05, right=0.99, bottom=0.06, top=0.95, wspace=0.22,
                            hspace=0.3)   # fixed margins: tight_layout draws the figure twice
        path = out / f'distributions_{name}.png'
        fig.savefig(path, dpi=100)
        plt.close(fig)
        written.append(path)
    m_col, mt_col = 'plant_node.sprung_mass', 'plant_node.unsprung_mass'
    if 'tyre_map' in parts and rows and m_col in rows[0] and mt_col in rows[0]:
        written.append(_tyre_map(rows, ctrls, m_col, mt_col, out, plt))
    return written


def _tyre_map(rows, ctrls, m_col, mt_col, out: Path, plt) -> Path:
    ms = sorted({float(r[m_col]) for r in rows})
    mts = sorted({r[mt_col] for r in rows}, key=lambda v: float(v.strip('[]').split(',')[0]))
    fig, axes = plt.subplots(1, len(ctrls), figsize=(3.2 * len(ctrls) + 1, 3.2), squeeze=False)
    for ax, c in zip(axes[0], ctrls):
        grid = np.full((len(mts), len(ms)), np.nan)
        for r in rows:
            if r['controller'] != c:
                continue
            try:
                v = max(float(r['tyre_load_ratio_front']), float(r['tyre_load_ratio_rear']))
            except (KeyError, ValueError):
                continue
            i, j = mts.index(r[mt_col]), ms.index(float(r[m_col]))
            grid[i, j] = v if np.isnan(grid[i, j]) else max(grid[i, j], v)
        vmax = max(1.0, float(np.nanmax(grid))) if np.isfinite(grid).any() else 1.0
        im = ax.imshow(grid, origin='lower', aspect='auto', vmin=0.0, vmax=vmax, cmap='viridis')
        ax.set_xticks(range(len(ms)), [f'{m:g}' for m in ms])
        ax.set_yticks(range(len(mts)), mts)
        ax.set_xlabel('M [kg]')
        ax.set_ylabel('m_t [kg]')
        ax.set_title(f'{c}: worst Fdyn/Fstat')
        for (i, j), v in np.ndenumerate(grid):
            if np.isfinite(v):
                ax.text(j, i, f'{v:.2f}', ha='center', va='center', color='w', fontsize=8)
        fig.colorbar(im, ax=ax, shrink=0.8)
    fig.subplots_adjust(left=0.1, right=0.98, bottom=0.16, top=0.9, wspace=0.35)
    path = out / 'worst_tyre_load_mass_grid.png'
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


SPLIT = (('comfort',), ('safety',), ('tyre_map',))
"""The figures drawn side by side: one process each (the tail after the last run: 0.66-0.79 s
against 0.74-1.03 s for two groups, comfort | safety and the tyre map, on two cores)."""


def _answer(rows, out: Path, parts) -> None:
    paths = write_figures(rows, out, parts)
    sys.stdout.write(json.dumps({'parts': list(parts), 'paths': [str(p) for p in paths],
                                 'pid': os.getpid()}) + '\n')   # one line: one pipe write
    sys.stdout.flush()


def draw_split(ask: Mapping) -> None:
    """The figure process's answer to `ask` (results, out, split): every group of the split
    but the first drawn by a fork of this process, matplotlib imported once for all; one
    JSON line per group on stdout (its parts, paths and process).  Where there is no fork,
    the groups are drawn one after the other."""
    rows = read_results(Path(ask['results']))
    out = Path(ask['out'])
    groups = [tuple(g) for g in ask['split']]
    forks = []
    if hasattr(os, 'fork'):
        for parts in groups[1:]:
            pid = os.fork()
            if pid == 0:   # the fork: its group, then out without the parent's exit handlers
                code = 1
                try:
                    _answer(rows, out, parts)
                    code = 0
                finally:
                    os._exit(code)
            forks.append(pid)
    for parts in groups[:1] if forks else groups:
        _answer(rows, out, parts)
    for pid in forks:
        os.waitpid(pid, 0)


class FigureProcess:
    """`write_figures` in a child process started before the study runs.

    The child imports matplotlib, about half a second of CPU, while this
    process starts the study, and draws the figures when asked: each group of
    `split` in a fork of its own (`draw_split`), side by side, so matplotlib is
    imported once, not once a group (0.5 s of CPU less while the study's
    threads want both cores).  The groups a child does not answer are drawn
    here.  A context manager: leaving it ends the child and its forks (their
    own process group).
    """

    def __init__(self, split: Sequence[Sequence[str]] = SPLIT):
        self.split = [tuple(g) for g in split]
        self.drawn_by: dict[tuple, int] = {}
        """the process that drew each group (for the tests)"""
        # the console script's child if it started one (`figure_child.start_early`), else a
        # new one; none at all means every figure is drawn here
        self._proc = figure_child.take() or figure_child.start()
        self._asked: Path | None = None

    def ask(self, results: Path, out: Path) -> None:
        """Ask the child for the figures of `results` in `out`, and go on (`collect` waits)."""
        out.mkdir(parents=True, exist_ok=True)
        self._asked = out
        if self._proc is None:
            return
        try:
            ask = {'results': str(results), 'out': str(out),
                   'split': [list(g) for g in self.split]}
            self._proc.stdin.write(json.dumps(ask) + '\n')
            self._proc.stdin.close()
        except (OSError, ValueError):   # the child or its pipe is gone: `collect` draws here
            self.close()

    def write(self, results: Path, out: Path,
              rows: Sequence[Mapping[str, str]]) -> list[Path]:
        """The figures of `results` (its `rows`) in `out`, as `write_figures`."""
        self.ask(results, out)
        return self.collect(rows)

    def collect(self, rows: Sequence[Mapping[str, str]]) -> list[Path]:
        """The figures `ask` asked for: the child's, and those it did not answer drawn here
        from `rows`, in the order of `FIGURES`."""
        out = self._asked
        answers: dict[tuple, list[Path]] = {}
        proc = self._proc
        try:
            if proc is not None:
                try:
                    for line in proc.stdout.read().splitlines():
                        got = json.loads(line)
                        answers[tuple(got['parts'])] = [Path(p) for p in got['paths']]
                        self.drawn_by[tuple(got['parts'])] = got['pid']
                    proc.wait(timeout=600)
                except (OSError, ValueError, KeyError, subprocess.TimeoutExpired):
                    pass
            drawn: dict[str, Path] = {}
            for parts in self.split:
                got = answers.get(parts)
                if got is None:
                    got = write_figures(rows, out, parts)
                for part, path in zip([p for p in FIGURES if p in parts], got):
                    drawn[part] = path
        finally:
            self.close()
        return [drawn[p] for p in FIGURES if p in drawn]

    def close(self) -> None:
        proc, self._proc = self._proc, None
        figure_child.end(proc)

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()
