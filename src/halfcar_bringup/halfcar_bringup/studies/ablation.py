"""The ablation of ``halfcar compare``: what each part of MFAFLC buys, on three roads.

`ablation_specs` gives the runs (metrics only, no bags), which compare hands
to its executor beside its own; `ablation_rows` tabulates their results.
"""

from __future__ import annotations

from typing import Any, Mapping, Sequence

from halfcar_controller import registry

from halfcar_bringup.run.runner import Sinks, run
from halfcar_bringup.run.spec import RunSpec
from halfcar_bringup.studies.tables import fmt

ABLATION = (
    ('MFAFLC', 'mfaflc', {}),
    ('MFAFLC without the fuzzy part (gamma = 0)', 'mfaflc', {'gamma': 0.0}),
    ('MFAFLC without the fractional term (k = 0)', 'mfaflc', {'fo_gain': 0.0}),
    ('iPID at MFAFLC\'s ESO bandwidth', 'ipid', 'same_eso'),
    ('iPID, paper-calibrated', 'ipid', {}),
)
"""Rows of the ablation table: label, controller, controller_params ('same_eso': MFAFLC's w0)."""

ABLATION_ROADS = ('sine', 'bump', 'random')
ABLATION_CAPTION = 'Ablation: what each part of MFAFLC buys'

_COLUMNS = (('sine', 'ss_pitch_rate_peak_degps', 'sine: ss peak θ̇ [deg/s]'),
            ('bump', 'heave_acc_rms_mps2', 'bump: RMS z̈c [m/s²]'),
            ('bump', 'settling_time_s', 'bump: settling [s]'),
            ('random', 'heave_acc_rms_mps2', 'random: RMS z̈c [m/s²]'),
            ('random', 'pitch_acc_rms_radps2', 'random: RMS θ̈ [rad/s²]'),
            ('random', 'tyre_load_ratio', 'random: Fdyn/Fstat'))


def _eso_bandwidth() -> float:
    return next(p.default for p in registry.get('mfaflc').parameters if p.name == 'eso_bandwidth')


def ablation_specs(plant: Mapping[str, Any] | None = None) -> list[tuple[int, str, RunSpec]]:
    """``(row, road, spec)`` of every ablation run, on the car of `plant` (nominal if None).

    Every observer-based row uses MFAFLC's ESO unless its label says otherwise.
    """
    w0 = _eso_bandwidth()
    out = []
    for i, (_, ctrl, params) in enumerate(ABLATION):
        params = {'eso_bandwidth': w0} if params == 'same_eso' else params
        for road in ABLATION_ROADS:
            out.append((i, road, RunSpec.from_sources(ctrl, road, plant=dict(plant or {}),
                                                      controller_params=dict(params))))
    return out


def ablation_rows(metrics: Mapping[tuple[int, str], Mapping[str, Any]]):
    """``(header, rows, note)`` of the ablation from the metrics of each ``(row, road)``."""
    note = (f'Nominal car; every ESO at ω0 = {_eso_bandwidth():g} rad/s unless the row says '
            'otherwise (the paper-calibrated iPID keeps its own). Random road: seed 1.')
    rows = []
    for i, (label, _, _) in enumerate(ABLATION):
        ms = {road: dict(metrics[(i, road)]) for road in ABLATION_ROADS}
        for m in ms.values():
            m['tyre_load_ratio'] = max(m['tyre_load_ratio_front'], m['tyre_load_ratio_rear'])
        rows.append([label] + [fmt(ms[r].get(k)) for r, k, _ in _COLUMNS])
    return ['variant'] + [h for _, _, h in _COLUMNS], rows, note


def ablation_markdown(header: Sequence[str], rows, note: str) -> str:
    """The ablation of `ablation_rows` as a Markdown section."""
    lines = [f'## {ABLATION_CAPTION}', '', note, '',
             '| ' + ' | '.join(header) + ' |', '|---|' + '---|' * (len(header) - 1)]
    lines += ['| ' + ' | '.join(r) + ' |' for r in rows]
    return '\n'.join(lines) + '\n'


def ablation_table(plant: Mapping[str, Any] | None = None) -> str:
    """The ablation as Markdown, its runs one after the other (what compare appends)."""
    metrics = {(i, road): run(spec, Sinks()).metrics for i, road, spec in ablation_specs(plant)}
    return ablation_markdown(*ablation_rows(metrics))
