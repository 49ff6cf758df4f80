"""What a comparison tabulates: the columns, the paper's numbers, metrics.md and metrics.csv.

The one table of these for ``halfcar compare``'s Markdown and CSV and for
report.html (`report.html.comparison_tables`).  `results` everywhere maps
``(road, controller)`` to ``(metrics, data)``.
"""

from __future__ import annotations

import csv
from pathlib import Path

PAPER_SINE_PITCH = {'passive': 1.7193, 'pid': 1.4373, 'ipid': 0.862, 'mfaflc': 0.5478}
"""Section 4.2, "maximum values of body angular acceleration": peak pitch rate [deg/s] (SPEC 8)."""

PAPER_SINE_HEAVE_REDUCTION = {'passive': 61.1, 'pid': 54.23, 'ipid': 33.15}
"""Section 4.2: MFAFLC's reduction of the peak vertical body acceleration against each [%]."""

COLUMNS = [
    ('heave_acc_peak_mps2', 'peak z̈c [m/s²]'),
    ('heave_acc_rms_mps2', 'RMS z̈c [m/s²]'),
    ('pitch_acc_peak_radps2', 'peak θ̈ [rad/s²]'),
    ('pitch_acc_rms_radps2', 'RMS θ̈ [rad/s²]'),
    ('pitch_rate_peak_degps', 'peak θ̇ [deg/s]'),
    ('heave_acc_wk_rms_mps2', 'Wk RMS z̈c [m/s²]'),
    ('deflection_ratio_front', 'defl/limit F'),
    ('deflection_ratio_rear', 'defl/limit R'),
    ('tyre_load_ratio_front', 'Fdyn/Fstat F'),
    ('tyre_load_ratio_rear', 'Fdyn/Fstat R'),
    ('force_ratio', 'peak u/umax'),
    ('force_saturated_share', 'saturated'),
]

DOSE_COLUMNS = [
    ('heave_acc_wk_vdv_mps175', 'VDV z̈c [m/s^1.75]'),
    ('heave_acc_wk_mtvv_mps2', 'MTVV z̈c [m/s²]'),
    ('heave_acc_wk_crest_factor', 'crest z̈c'),
    ('pitch_acc_we_rms_radps2', 'We RMS θ̈ [rad/s²]'),
    ('pitch_acc_we_vdv_radps175', 'VDV θ̈ [rad/s^1.75]'),
    ('pitch_acc_we_mtvv_radps2', 'MTVV θ̈ [rad/s²]'),
]
"""ISO 2631-1 beyond the weighted RMS (docs/metrics.md): Wk heave, We pitch."""

EFFORT_COLUMNS = [
    ('deflection_rms_m_front', 'RMS defl F [m]'),
    ('deflection_rms_m_rear', 'RMS defl R [m]'),
    ('tyre_load_rms_ratio_front', 'RMS Fdyn/Fstat F'),
    ('tyre_load_rms_ratio_rear', 'RMS Fdyn/Fstat R'),
    ('tyre_liftoff_share_front', 'lift-off F'),
    ('tyre_liftoff_share_rear', 'lift-off R'),
    ('force_rms_n_front', 'RMS u F [N]'),
    ('force_rms_n_rear', 'RMS u R [N]'),
    ('power_mean_w', 'mean |u ḋ| [W]'),
    ('energy_per_km_jpkm', 'energy [J/km]'),
    ('force_rate_peak_nps_front', 'peak |u̇| F [N/s]'),
    ('force_rate_peak_nps_rear', 'peak |u̇| R [N/s]'),
]
"""Road holding, travel and actuator effort (docs/metrics.md)."""

GROUPS = (('', COLUMNS), ('ISO 2631-1 dose', DOSE_COLUMNS),
          ('travel, road holding, effort', EFFORT_COLUMNS))
"""The column groups of a window, each a table: (caption suffix, columns)."""


def write_csv(results, path: Path) -> None:
    """Long format: road, controller, metric, value."""
    with path.open('w', newline='') as f:
        w = csv.writer(f)
        w.writerow(['road', 'controller', 'metric', 'value'])
        for (road, ctrl), (metrics, _) in results.items():
            for k, v in metrics.items():
                w.writerow([road, ctrl, k, v])


def fmt(v) -> str:
    """A Markdown cell: 4 significant digits for floats, "–" for nothing."""
    if v is None:
        return '–'
    if isinstance(v, float):
        return f'{v:.4g}'
    return str(v)


def _reduction(ours: float, other: float) -> float:
    return 100.0 * (other - ours) / other if other else float('nan')


EXTRA_KEYS = ('settling_time_s', 'heave_acc_fft_peak_mps2', 'pitch_acc_fft_peak_radps2')
"""Per-road metrics shown in a table of their own when present (bump settling, random spectra)."""


def road_tables(results):
    """What metrics.md and report.html tabulate per road, from the metrics present.

    Yields ``(road, {controller: metrics}, windows, extra)``: `windows` lists
    ``(prefix, caption, [(key, header), ...])`` for the whole run and the steady state,
    one per column group of `GROUPS`,
    `extra` the `EXTRA_KEYS` present.
    """
    for road in dict.fromkeys(r for r, _ in results):
        rows = {c: m for (r, c), (m, _) in results.items() if r == road}
        windows = []
        for prefix, caption in (('', 'whole run'), ('ss_', 'steady state')):
            for group, columns in GROUPS:
                cols = [(prefix + k, h) for k, h in columns
                        if any(prefix + k in m for m in rows.values())]
                if cols:
                    windows.append((prefix, f'{caption}: {group}' if group else caption, cols))
        extra = [k for k in EXTRA_KEYS if any(k in m for m in rows.values())]
        yield road, rows, windows, extra


def markdown(results) -> str:
    """The comparison as Markdown: one table per road, then the paper's headline numbers."""
    lines = ['# Controller comparison', '',
             'Nominal car (M = 500 kg, m_t = 30 kg), presets of SPEC §4. '
             'Metric definitions: docs/metrics.md. Lower is better everywhere but the '
             'crest factors (a shape of the signal: above 9 ISO 2631-1 asks for VDV and '
             'MTVV beside the RMS).', '']
    for road, rows, windows, extra in road_tables(results):
        for _, caption, cols in windows:
            lines += [f'## {road} road — {caption}', '',
                      '| controller | ' + ' | '.join(h for _, h in cols) + ' |',
                      '|---|' + '---|' * len(cols)]
            for ctrl, m in rows.items():
                lines.append(f'| {ctrl} | ' + ' | '.join(fmt(m.get(k)) for k, _ in cols) + ' |')
            lines.append('')
        if extra:
            lines += ['| controller | ' + ' | '.join(extra) + ' |', '|---|' + '---|' * len(extra)]
            for ctrl, m in rows.items():
                lines.append(f'| {ctrl} | ' + ' | '.join(fmt(m.get(k)) for k in extra) + ' |')
            lines.append('')
    sine = {c: m for (r, c), (m, _) in results.items() if r == 'sine'}
    if sine:
        lines += ['## The paper\'s headline numbers (sine road, steady state t ≥ 5 s)', '',
                  '| quantity | paper | ours |', '|---|---|---|']
        for ctrl, paper in PAPER_SINE_PITCH.items():
            ours = sine.get(ctrl, {}).get('ss_pitch_rate_peak_degps')
            lines.append(f'| peak pitch rate, {ctrl} [deg/s] | {paper} | {fmt(ours)} |')
        for ctrl in PAPER_SINE_PITCH:
            ours = sine.get(ctrl, {}).get('ss_pitch_acc_peak_radps2')
            lines.append(f'| peak pitch acceleration, {ctrl} [rad/s²] | – (the paper\'s '
                         f'"angular acceleration" reads as pitch rate, SPEC §8) | {fmt(ours)} |')
        mf = sine.get('mfaflc', {}).get('ss_heave_acc_peak_mps2')
        for ctrl, paper in PAPER_SINE_HEAVE_REDUCTION.items():
            other = sine.get(ctrl, {}).get('ss_heave_acc_peak_mps2')
            ours = None if mf is None or other is None else _reduction(mf, other)
            lines.append(f'| MFAFLC peak z̈c reduction vs {ctrl} [%] | {paper} | {fmt(ours)} |')
        lines.append('')
    return '\n'.join(lines)


