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
    ('heave_acc_wk_rms_mps2', 'Wk RMS z̈c', True),
    ('heave_acc_wk_vdv_mps175', 'Wk VDV z̈c', True),
    ('pitch_acc_we_rms_radps2', 'We RMS θ̈', True),
    ('pitch_rate_peak_degps', 'peak θ̇', True),
    ('deflection_rms_m', 'RMS travel', True),
    ('deflection_ratio', 'peak travel/limit', True),
    ('tyre_load_rms_ratio', 'RMS dyn. tyre load', True),
    ('tyre_load_ratio', 'peak dyn. tyre load', True),
    ('tyre_liftoff_share', 'lift-off share', False),
    ('force_rms_n', 'RMS force [N]', False),
    ('power_mean_w', 'mean |u ḋ| [W]', False),
)
"""(metric, label, relative): the leaderboard's columns, lower is better for each; a relative
one is shown as % against the passive car, the others (the passive car has no actuator, and
rarely a lift-off) as the family's mean value."""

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

    The passive car's own entry, and a metric that is not relative, hold mean values instead.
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
            for key, _, relative in LEADERBOARD:
                if ctrl == REFERENCE or not relative:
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


def cell(v: float, percent: bool) -> str:
    """A leaderboard entry as text: a signed percentage or a value, '–' for none."""
    if not math.isfinite(v):
        return '–'
    return f'{v:+.1f} %' if percent else f'{v:.4g}'


def markdown(board: Mapping[str, Mapping[str, Mapping[str, Any]]],
             flags: Sequence[tuple[str, str, str]], tag: str, command: str = '') -> str:
    """suite.md: the leaderboard per family, then every case that broke a limit."""
    lines = [f'# Suite {tag}', '']
    if command:
        lines += [f'`{command}`', '']
    lines += ['Each % entry: the mean over the family\'s cases of 100 (x / x_passive - 1), '
              'lower is better; the passive row and the effort and lift-off columns give mean '
              'values. "limits" counts the cases with a broken limit (listed below).', '']
    header = ['controller', *(label for _, label, _ in LEADERBOARD), 'limits']
    for fam, entries in board.items():
        lines += [f'## {fam}', '', '| ' + ' | '.join(header) + ' |',
                  '|' + '---|' * len(header)]
        for ctrl, e in entries.items():
            cells = [cell(e[k], relative and ctrl != REFERENCE) for k, _, relative in LEADERBOARD]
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
