"""``halfcar compare``: every controller on every road, with tables and figures."""

from __future__ import annotations

import csv
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any, Sequence

from halfcar_plant.model import VehicleParams

from .scenarios import RunSpec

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


def _one(spec: RunSpec, out: Path):
    from .bagio import read_bag
    from .cli import record_run

    bag = out / f'{spec.controller}_{spec.road}'
    metrics, stats = record_run(spec, bag, quiet=True)
    return spec, metrics, read_bag(bag), stats.interrupted


def run_comparison(specs: Sequence[RunSpec], out: Path, jobs: int = 2, should_stop=None,
                   figures: bool = True) -> Path:
    """Run `specs` in `jobs` processes; write bags, metrics.md, metrics.csv, figures to `out`."""
    out.mkdir(parents=True, exist_ok=True)
    results: dict[tuple[str, str], tuple[dict[str, Any], Any]] = {}
    if jobs > 1 and len(specs) > 1:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            futures = [pool.submit(_one, s, out) for s in specs]
            for fut in futures:
                spec, metrics, run, _ = fut.result()
                results[(spec.road, spec.controller)] = (metrics, run)
                print(f'done: {spec.controller} on {spec.road}', file=sys.stderr, flush=True)
    else:
        for s in specs:
            if should_stop is not None and should_stop():
                break
            spec, metrics, run, _ = _one(s, out)
            results[(spec.road, spec.controller)] = (metrics, run)
            print(f'done: {spec.controller} on {spec.road}', file=sys.stderr, flush=True)
    write_csv(results, out / 'metrics.csv')
    md = markdown(results)
    if {'sine', 'bump', 'random'} <= {r for r, _ in results} and \
            {'mfaflc', 'ipid'} <= {c for _, c in results}:   # the full comparison
        md += '\n' + ablation_table(specs[0].plant)
    (out / 'metrics.md').write_text(md)
    if figures:
        from .figures import road_figures

        vehicle = VehicleParams.from_parameters(specs[0].plant)
        for road in dict.fromkeys(r for r, _ in results):
            runs = {c: run for (r, c), (_, run) in results.items() if r == road}
            road_figures(runs, road, vehicle, out / 'figures')
    return out


def write_csv(results, path: Path) -> None:
    """Long format: road, controller, metric, value."""
    with path.open('w', newline='') as f:
        w = csv.writer(f)
        w.writerow(['road', 'controller', 'metric', 'value'])
        for (road, ctrl), (metrics, _) in results.items():
            for k, v in metrics.items():
                w.writerow([road, ctrl, k, v])


def _fmt(v) -> str:
    if v is None:
        return '–'
    if isinstance(v, float):
        return f'{v:.4g}'
    return str(v)


def _reduction(ours: float, other: float) -> float:
    return 100.0 * (other - ours) / other if other else float('nan')


def markdown(results) -> str:
    """The comparison as Markdown: one table per road, then the paper's headline numbers."""
    lines = ['# Controller comparison', '',
             'Nominal car (M = 500 kg, m_t = 30 kg), presets of SPEC §4. '
             'Metric definitions: docs/metrics.md. Lower is better everywhere.', '']
    roads = list(dict.fromkeys(r for r, _ in results))
    for road in roads:
        rows = {c: m for (r, c), (m, _) in results.items() if r == road}
        for prefix, caption in (('', 'whole run'), ('ss_', 'steady state')):
            cols = [(prefix + k, h) for k, h in COLUMNS
                    if any(prefix + k in m for m in rows.values())]
            if not cols:
                continue
            lines += [f'## {road} road — {caption}', '',
                      '| controller | ' + ' | '.join(h for _, h in cols) + ' |',
                      '|---|' + '---|' * len(cols)]
            for ctrl, m in rows.items():
                lines.append(f'| {ctrl} | ' + ' | '.join(_fmt(m.get(k)) for k, _ in cols) + ' |')
            lines.append('')
        extra = [k for k in ('settling_time_s', 'heave_acc_fft_peak_mps2',
                             'pitch_acc_fft_peak_radps2')
                 if any(k in m for m in rows.values())]
        if extra:
            lines += ['| controller | ' + ' | '.join(extra) + ' |', '|---|' + '---|' * len(extra)]
            for ctrl, m in rows.items():
                lines.append(f'| {ctrl} | ' + ' | '.join(_fmt(m.get(k)) for k in extra) + ' |')
            lines.append('')
    sine = {c: m for (r, c), (m, _) in results.items() if r == 'sine'}
    if sine:
        lines += ['## The paper\'s headline numbers (sine road, steady state t ≥ 5 s)', '',
                  '| quantity | paper | ours |', '|---|---|---|']
        for ctrl, paper in PAPER_SINE_PITCH.items():
            ours = sine.get(ctrl, {}).get('ss_pitch_rate_peak_degps')
            lines.append(f'| peak pitch rate, {ctrl} [deg/s] | {paper} | {_fmt(ours)} |')
        for ctrl in PAPER_SINE_PITCH:
            ours = sine.get(ctrl, {}).get('ss_pitch_acc_peak_radps2')
            lines.append(f'| peak pitch acceleration, {ctrl} [rad/s²] | – (the paper\'s '
                         f'"angular acceleration" reads as pitch rate, SPEC §8) | {_fmt(ours)} |')
        mf = sine.get('mfaflc', {}).get('ss_heave_acc_peak_mps2')
        for ctrl, paper in PAPER_SINE_HEAVE_REDUCTION.items():
            other = sine.get(ctrl, {}).get('ss_heave_acc_peak_mps2')
            ours = None if mf is None or other is None else _reduction(mf, other)
            lines.append(f'| MFAFLC peak z̈c reduction vs {ctrl} [%] | {paper} | {_fmt(ours)} |')
        lines.append('')
    return '\n'.join(lines)


ABLATION = (
    ('MFAFLC', 'mfaflc', {}),
    ('MFAFLC without the fuzzy part (gamma = 0)', 'mfaflc', {'gamma': 0.0}),
    ('MFAFLC without the fractional term (k = 0)', 'mfaflc', {'fo_gain': 0.0}),
    ('iPID at MFAFLC\'s ESO bandwidth', 'ipid', 'same_eso'),
    ('iPID, paper-calibrated', 'ipid', {}),
)
"""Rows of the ablation table: label, controller, controller_params ('same_eso': MFAFLC's w0)."""


def ablation_table(plant=None) -> str:
    """What each part of MFAFLC buys: the ablation rows on the three roads, as Markdown.

    Runs in memory (no bags); every observer-based row uses MFAFLC's ESO unless its label
    says otherwise.
    """
    from halfcar_controller import registry

    from .metrics import compute_metrics
    from .scenarios import PRESETS, simulate

    plant = dict(plant or {})
    vehicle = VehicleParams.from_parameters(plant)
    w0 = next(p.default for p in registry.get('mfaflc').parameters if p.name == 'eso_bandwidth')
    cols = (('sine', 'ss_pitch_rate_peak_degps', 'sine: ss peak θ̇ [deg/s]'),
            ('bump', 'heave_acc_rms_mps2', 'bump: RMS z̈c [m/s²]'),
            ('bump', 'settling_time_s', 'bump: settling [s]'),
            ('random', 'heave_acc_rms_mps2', 'random: RMS z̈c [m/s²]'),
            ('random', 'pitch_acc_rms_radps2', 'random: RMS θ̈ [rad/s²]'),
            ('random', 'tyre_load_ratio', 'random: Fdyn/Fstat'))
    lines = ['## Ablation: what each part of MFAFLC buys', '',
             f'Nominal car; every ESO at ω0 = {w0:g} rad/s unless the row says otherwise '
             '(the paper-calibrated iPID keeps its own). Random road: seed 1.', '',
             '| variant | ' + ' | '.join(h for _, _, h in cols) + ' |',
             '|---|' + '---|' * len(cols)]
    for label, ctrl, params in ABLATION:
        params = {'eso_bandwidth': w0} if params == 'same_eso' else params
        ms = {}
        for road in ('sine', 'bump', 'random'):
            run, _ = simulate(RunSpec(ctrl, road, plant=plant, controller_params=dict(params)))
            ms[road] = compute_metrics(run, vehicle,
                                       steady_state_from=PRESETS[road].steady_state_from,
                                       bump=(road == 'bump'))
            ms[road]['tyre_load_ratio'] = max(ms[road]['tyre_load_ratio_front'],
                                              ms[road]['tyre_load_ratio_rear'])
        lines.append(f'| {label} | ' + ' | '.join(_fmt(ms[r].get(k)) for r, k, _ in cols) + ' |')
    lines.append('')
    return '\n'.join(lines)
