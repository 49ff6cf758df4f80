"""Figures of ``halfcar suite``: the closed-loop frequency responses and the leaderboard.

`frequency_figure` draws, from the suite's frequency-response rows, the gain of
each controller (points: the nonlinear simulation's tone fit) against frequency,
with the passive car's linear prediction as a line and the invariant frequencies
(`studies.frequency.invariant_frequencies`) as vertical lines: the wheel-hop
frequency on the body accelerations, the travel invariant on the deflection.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from halfcar_bringup.report.figures import LABEL, STYLE
from halfcar_bringup.studies.frequency import (LINEAR_PREDICTIONS, closed_loop_response,
                                               invariant_frequencies)
from halfcar_bringup.studies.frontier import main_gain
from halfcar_bringup.studies.leaderboard import LEADERBOARD, REFERENCE, value

PANELS = (
    # (tone input, fitted signal, its row key, y label, invariant drawn)
    ('heave', 'heave_acc', 'fr_heave_acc_mps2_per_m', '|z̈c| / |z0|  [1/s²]', 'wheel_hop'),
    ('pitch', 'pitch_acc', 'fr_pitch_acc_radps2_per_m', '|θ̈| / |z0|  [rad/(s² m)]',
     'wheel_hop'),
    ('heave', 'deflection_front', 'fr_deflection_front_m_per_m', '|front travel| / |z0|',
     'travel_heave'),
    ('pitch', 'deflection_front', 'fr_deflection_front_m_per_m', '|front travel| / |z0|',
     'travel_pitch'),
    ('heave', 'tyre_load_front', 'fr_tyre_load_front_n_per_m', '|front dyn. tyre load| / |z0|'
     '  [N/m]', None),
    ('pitch', 'tyre_load_front', 'fr_tyre_load_front_n_per_m', '|front dyn. tyre load| / |z0|'
     '  [N/m]', None),
)



def _colour(ctrl: str):
    """The controller's colour in every figure of the project (`figures.STYLE`), or None."""
    return STYLE.get(ctrl, {}).get('color')

def _pyplot():
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    return plt


def _points(rows, ctrl: str, tone_input: str, key: str) -> tuple[np.ndarray, np.ndarray]:
    pts = []
    for r in rows:
        if r.get('controller') == ctrl and r.get('family') == 'frequency' \
                and r['case'].startswith(f'fr_{tone_input}_'):
            try:
                pts.append((float(r['fr_frequency_hz']), float(r[key])))
            except (KeyError, ValueError):
                continue
    pts.sort()
    return np.array([p[0] for p in pts]), np.array([p[1] for p in pts])


def frequency_figure(rows: Sequence[Mapping[str, str]], out: Path,
                     dt: float = 1e-3) -> Path | None:
    """``frequency_response.png`` of the frequency-response rows, or None if there are none;
    the prediction holds the road over `dt` [s] as the plant does (the suite's 1 kHz)."""
    if not any(r.get('family') == 'frequency' for r in rows):
        return None
    plt = _pyplot()
    ctrls = list(dict.fromkeys(r['controller'] for r in rows))
    inv = invariant_frequencies()
    fig, axes = plt.subplots(3, 2, figsize=(12, 11), squeeze=False)
    fl = np.geomspace(0.5, 25.0, 300)
    gains = {c: LINEAR_PREDICTIONS[c]() for c in ctrls if c in LINEAR_PREDICTIONS}
    for ax, (tone_input, signal, key, ylabel, invariant) in zip(axes.flat, PANELS):
        for ctrl in ctrls:
            f, g = _points(rows, ctrl, tone_input, key)
            if f.size:
                dots, = ax.plot(f, g, 'o-' if ctrl != REFERENCE else 's', ms=4, lw=0.8,
                                color=_colour(ctrl), label=LABEL.get(ctrl, ctrl))
                if ctrl in gains:
                    ax.plot(fl, closed_loop_response(fl, tone_input, gains[ctrl], dt=dt)[signal],
                            '-.', lw=0.9, alpha=0.8, color=dots.get_color(),
                            label=f'{LABEL.get(ctrl, ctrl)}, linearised')
        if invariant:
            ax.axvline(inv[invariant], color='grey', lw=1, ls=':')
            ax.annotate(f'{invariant.replace("_", " ")} {inv[invariant]:.2f} Hz',
                        (inv[invariant], 0.03), xycoords=('data', 'axes fraction'),
                        fontsize=8, ha='right', va='bottom', rotation=90, color='grey')
        ax.set_xscale('log')
        ax.set_yscale('log')
        phase = 'in phase' if tone_input == 'heave' else 'in anti-phase'
        ax.set_title(f'{tone_input} input (wheels {phase})',
                     fontsize=10)
        ax.set_ylabel(ylabel, fontsize=9)
        ax.set_xlabel('road frequency [Hz]', fontsize=9)
        ax.grid(True, which='both', alpha=0.25)
    axes[2, 0].legend(fontsize=8, loc='lower right')
    fig.subplots_adjust(left=0.08, right=0.98, bottom=0.05, top=0.96, wspace=0.22, hspace=0.32)
    out.mkdir(parents=True, exist_ok=True)
    path = out / 'frequency_response.png'
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def leaderboard_figure(board: Mapping[str, Mapping[str, Mapping[str, float]]],
                       out: Path) -> Path | None:
    """``leaderboard.png``: per family, each controller's % against the passive car per metric."""
    fams = [f for f, e in board.items() if len(e) > 1]
    if not fams:
        return None
    plt = _pyplot()
    fig, axes = plt.subplots(len(fams), 1, figsize=(12, 0.6 + 2.6 * len(fams)), squeeze=False,
                             layout='constrained')
    for ax, fam in zip(axes.flat, fams):
        ctrls = [c for c in board[fam] if c != REFERENCE]
        width = 0.8 / max(1, len(ctrls))
        ranked = [(k, label) for k, label, relative in LEADERBOARD if relative]
        x = np.arange(len(ranked))
        for i, ctrl in enumerate(ctrls):
            vals = [board[fam][ctrl][k] for k, _ in ranked]
            ax.bar(x + i * width, [v if math.isfinite(v) else 0.0 for v in vals], width,
                   color=_colour(ctrl), label=LABEL.get(ctrl, ctrl))
        ax.axhline(0.0, color='k', lw=0.8)
        ax.set_xticks(x + 0.4 - width / 2, [label for _, label in ranked], fontsize=8)
        ax.set_ylabel('% vs passive', fontsize=9)
        ax.set_title(fam, fontsize=10)
        ax.grid(True, axis='y', alpha=0.3)
    axes.flat[0].legend(fontsize=8, ncol=len(board[fams[0]]))
    out.mkdir(parents=True, exist_ok=True)
    path = out / 'leaderboard.png'
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


FRONTIER_AXES = (('tyre_load_rms_ratio', 'RMS dynamic tyre load / static load (worse corner)'),
                 ('deflection_rms_m', 'RMS suspension travel [m] (worse corner)'))


def frontier_figure(rows: Sequence[Mapping[str, str]], out: Path) -> Path | None:
    """``frontier.png``: Wk RMS z̈c against RMS tyre load and RMS travel, a curve per controller
    through its main gain's values (the default marked), the passive car a point."""
    if not rows:
        return None
    plt = _pyplot()
    ctrls = list(dict.fromkeys(r['controller'] for r in rows))
    fig, axes = plt.subplots(1, 2, figsize=(13, 5.2), squeeze=False)
    for ax, (xkey, xlabel) in zip(axes.flat, FRONTIER_AXES):
        for ctrl in ctrls:
            mine = [r for r in rows if r['controller'] == ctrl and r.get('status') != '']
            pts = sorted((_value_or_nan(r, 'value'), value(r, xkey),
                          value(r, 'heave_acc_wk_rms_mps2'), r) for r in mine)
            if not pts:
                continue
            line, = ax.plot([p[1] for p in pts], [p[2] for p in pts],
                            's' if len(pts) == 1 else '.-', ms=6, lw=1, color=_colour(ctrl),
                            label=LABEL.get(ctrl, ctrl))
            default = [p for p in pts if _is_default(p[3])]
            ax.plot([p[1] for p in default], [p[2] for p in default], 'o', ms=9,
                    mfc='none', color=line.get_color())
        ax.set_xlabel(xlabel, fontsize=9)
        ax.set_ylabel('Wk RMS z̈c [m/s²]', fontsize=9)
        ax.grid(True, alpha=0.3)
    axes[0, 0].legend(fontsize=8, title='circles: defaults', title_fontsize=8)
    case = rows[0].get('case', '')
    fig.suptitle(f'Comfort against road holding and travel, each controller\'s main gain '
                 f'swept ({case})', fontsize=10)
    fig.subplots_adjust(left=0.07, right=0.99, bottom=0.1, top=0.91, wspace=0.2)
    out.mkdir(parents=True, exist_ok=True)
    path = out / 'frontier.png'
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def _value_or_nan(row, key) -> float:
    try:
        return float(row.get(key, ''))
    except ValueError:
        return math.nan


def _is_default(row) -> bool:
    """The run at the controller's default parameters (no gain, or the gain's default)."""
    gain = main_gain(row['controller'])
    return gain is None or _value_or_nan(row, 'value') == gain[1]
