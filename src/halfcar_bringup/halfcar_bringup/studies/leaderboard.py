"""The suite's leaderboard: each metric against the passive car on the same case, per family.

For a controller c, a family F and a metric m, the entry is the mean over F's
cases of ``100 (m_c / m_passive - 1)`` [%]: negative is better for every metric
listed.  A per-corner metric is the worse corner (the larger value).  Cases that
break a limit are counted beside the entries and listed, never left out; the
frequency-response family is drawn (`report.suite_figures`), not ranked.
"""

from __future__ import annotations

import math
from typing import Any, Mapping, Sequence

from halfcar_bringup.studies.suite import KEY_COLUMNS

LEADERBOARD = (
    ('heave_acc_wk_rms_mps2', 'Wk RMS z̈c'),
    ('heave_acc_rms_mps2', 'RMS z̈c'),
    ('pitch_acc_rms_radps2', 'RMS θ̈'),
    ('pitch_rate_peak_degps', 'peak θ̇'),
    ('deflection_ratio', 'peak travel/limit'),
    ('tyre_load_ratio', 'peak dyn. tyre load/static'),
)
"""(metric, label): the leaderboard's columns, lower is better for each."""

REFERENCE = 'passive'
UNRANKED = ('frequency',)
"""Families drawn as frequency responses, not ranked."""


def value(row: Mapping[str, Any], key: str) -> float:
    """`key` of a row as a float; a corner pair's stem gives the worse corner; nan if absent."""
    if key in row:
        return _float(row[key])
    pair = [_float(row.get(f'{key}_{c}')) for c in ('front', 'rear')]
    return max(pair) if all(math.isfinite(v) for v in pair) else math.nan


def _float(v) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def flagged(rows: Sequence[Mapping[str, Any]]) -> list[tuple[str, str, str]]:
    """(controller, case, status) of every row whose status is not ``ok``."""
    return [(r['controller'], r['case'], r['status']) for r in rows if r.get('status') != 'ok']


def leaderboard(rows: Sequence[Mapping[str, Any]]) -> dict[str, dict[str, dict[str, Any]]]:
    """``{family: {controller: {metric: mean % vs passive, 'cases': n, 'flagged': k}}}``.

    The passive car's own entry holds the family's mean absolute values instead.
    """
    by_key = {tuple(r[c] for c in KEY_COLUMNS): r for r in rows}
    families = list(dict.fromkeys(r.get('family', '') for r in rows))
    controllers = list(dict.fromkeys(r['controller'] for r in rows))
    board: dict[str, dict[str, dict[str, Any]]] = {}
    for fam in families:
        if fam in UNRANKED:
            continue
        cases = list(dict.fromkeys(r['case'] for r in rows if r.get('family') == fam))
        board[fam] = {}
        for ctrl in controllers:
            mine = [by_key.get((ctrl, case)) for case in cases]
            mine = [r for r in mine if r is not None]
            entry: dict[str, Any] = {'cases': len(mine),
                                     'flagged': sum(r.get('status') != 'ok' for r in mine)}
            for key, _ in LEADERBOARD:
                if ctrl == REFERENCE:
                    vals = [value(r, key) for r in mine]
                else:
                    vals = []
                    for r in mine:
                        ref = by_key.get((REFERENCE, r['case']))
                        x, x0 = value(r, key), value(ref, key) if ref else math.nan
                        if math.isfinite(x) and math.isfinite(x0) and x0 > 0:
                            vals.append(100.0 * (x / x0 - 1.0))
                vals = [v for v in vals if math.isfinite(v)]
                entry[key] = sum(vals) / len(vals) if vals else math.nan
            board[fam][ctrl] = entry
    return board


def _cell(v: float, percent: bool) -> str:
    if not math.isfinite(v):
        return '–'
    return f'{v:+.1f} %' if percent else f'{v:.4g}'


def markdown(board: Mapping[str, Mapping[str, Mapping[str, Any]]],
             flags: Sequence[tuple[str, str, str]], tag: str, command: str = '') -> str:
    """suite.md: the leaderboard per family, then every case that broke a limit."""
    lines = [f'# Suite {tag}', '']
    if command:
        lines += [f'`{command}`', '']
    lines += ['Each entry: the mean over the family\'s cases of 100 (x / x_passive - 1) [%], '
              'lower is better; the passive row gives its mean absolute values. '
              '"limits" counts the cases with a broken limit (listed below).', '']
    header = ['controller', *(label for _, label in LEADERBOARD), 'limits']
    for fam, entries in board.items():
        lines += [f'## {fam}', '', '| ' + ' | '.join(header) + ' |',
                  '|' + '---|' * len(header)]
        for ctrl, e in entries.items():
            cells = [_cell(e[k], ctrl != REFERENCE) for k, _ in LEADERBOARD]
            lines.append(f'| {ctrl} | ' + ' | '.join(cells)
                         + f' | {e["flagged"]} of {e["cases"]} |')
        lines.append('')
    lines += ['## Limits broken', '']
    if flags:
        lines += ['| controller | case | status |', '|---|---|---|']
        lines += [f'| {c} | {case} | {s} |' for c, case, s in flags]
    else:
        lines.append('None: every controller kept every limit on every case.')
    return '\n'.join(lines) + '\n'
