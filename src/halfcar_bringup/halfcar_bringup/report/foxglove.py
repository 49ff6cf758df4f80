"""The Foxglove layout of a halfcar run, shipped with the package and written beside each bag.

Six plots, every series a message path into the recorded topics (SPEC
section 2), plotted against the header stamp (sim time): road heights, heave
and pitch acceleration, pitch rate, suspension deflections with the y axis at
± the deflection limit, dynamic tyre loads at ± the static load, actuator
forces at ± the force limit. The JSON is the layout format of the Foxglove
SDK (``foxglove.layouts``, version 1); it is built here as plain dicts so that
writing it costs no import of the SDK (tests/test_layout.py checks it against
the SDK's own classes). The copy beside a bag takes that run's limits.
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path
from typing import Any, Sequence

from halfcar_bags.target import LAYOUT_NAME

LAYOUT_FILE = Path(__file__).parent.parent / 'layouts' / 'halfcar.foxglove.json'
"""The shipped layout (nominal car, namespace /halfcar)."""

BAG_LAYOUT_NAME = LAYOUT_NAME
"""Its copy inside every bag directory halfcar writes (a file `target.replaceable` lets
``--force`` replace with the bag)."""

NOMINAL = {'deflection_limit': 0.1, 'force_limit': 2500.0, 'static_load': (2744.0, 2744.0)}
"""Limits of the nominal car (SPEC section 4 and 7) for the shipped file."""

_PATH = re.compile(r'^(?P<topic>/[A-Za-z0-9_/]+?)\.(?P<field>[A-Za-z_][A-Za-z0-9_.\[\]]*)$')


def _series(value: str, label: str) -> dict[str, Any]:
    return {'value': value, 'label': label, 'timestampMethod': 'headerStamp', 'enabled': True}


def _plot(title: str, ylabel: str, series: Sequence[dict], limit: float | None = None):
    config: dict[str, Any] = {'paths': list(series), 'showLegend': True,
                              'legendDisplay': 'floating', 'yAxisLabel': ylabel,
                              'isSynced': True, 'xAxisVal': 'timestamp'}
    if limit is not None:
        config.update(minYValue=-float(limit), maxYValue=float(limit))
    return {'type': 'panel', 'panelType': 'Plot', 'config': config, 'title': title, 'version': 1}


def _split(direction: str, items: Sequence[dict]) -> dict[str, Any]:
    return {'type': 'split', 'direction': direction,
            'items': [{'proportion': 1, 'content': c} for c in items]}


def build_layout(namespace: str = '/halfcar', deflection_limit: float = 0.1,
                 force_limit: float = 2500.0,
                 static_load: Sequence[float] = (2744.0, 2744.0)) -> dict[str, Any]:
    """The layout for topics under `namespace` and a car with these limits [m, N, N]."""
    ns = '/' + namespace.strip('/')
    p = (ns if ns != '/' else '') + '/'
    fs, rs = (float(v) for v in static_load)
    top = [
        _plot('Road heights z01, z02', 'm', [
            _series(f'{p}road/profile.position[0]', 'front'),
            _series(f'{p}road/profile.position[1]', 'rear')]),
        _plot('Body heave and pitch acceleration', 'm/s² | rad/s²', [
            _series(f'{p}body/accel.accel.linear.z', 'heave z̈c [m/s²]'),
            _series(f'{p}body/accel.accel.angular.y', 'pitch θ̈ [rad/s²]')]),
        _plot('Pitch rate θ̇', 'rad/s', [
            _series(f'{p}state.velocity[1]', 'pitch rate [rad/s]')]),
    ]
    bottom = [
        _plot(f'Suspension deflection (axis = ± limit {deflection_limit:g} m)', 'm', [
            _series(f'{p}suspension/deflection.position[0]', 'front'),
            _series(f'{p}suspension/deflection.position[1]', 'rear')], limit=deflection_limit),
        _plot(f'Dynamic tyre load (axis = ± static {max(fs, rs):.0f} N; '
              f'front {fs:.0f}, rear {rs:.0f})', 'N', [
            _series(f'{p}tyre/load.effort[0]', 'front'),
            _series(f'{p}tyre/load.effort[1]', 'rear')], limit=max(fs, rs)),
        _plot(f'Actuator force (axis = ± saturation {force_limit:g} N)', 'N', [
            _series(f'{p}actuator/force.effort[0]', 'u1 front'),
            _series(f'{p}actuator/force.effort[1]', 'u2 rear')], limit=force_limit),
    ]
    return {'version': 1, 'content': _split('column', [_split('row', top),
                                                       _split('row', bottom)])}


def series_paths(layout: dict[str, Any]) -> list[str]:
    """Every message path that a panel of `layout` plots."""
    found: list[str] = []

    def walk(node):
        if isinstance(node, dict):
            if node.get('type') == 'panel':
                found.extend(s['value'] for s in node.get('config', {}).get('paths', []))
            for v in node.values():
                walk(v)
        elif isinstance(node, list):
            for v in node:
                walk(v)

    walk(layout)
    return found


def split_path(path: str) -> tuple[str, list[str | int]]:
    """``/ns/topic.a.b[1]`` -> (``/ns/topic``, ``['a', 'b', 1]``)."""
    m = _PATH.match(path)
    if m is None:
        raise ValueError(f'{path!r} is not a topic.field message path')
    parts: list[str | int] = []
    for token in re.findall(r'[A-Za-z_][A-Za-z0-9_]*|\[\d+\]', m['field']):
        parts.append(int(token[1:-1]) if token.startswith('[') else token)
    return m['topic'], parts


def to_json(layout: dict[str, Any]) -> str:
    """The layout as the JSON text that Foxglove imports."""
    return json.dumps(layout, indent=2, ensure_ascii=False) + '\n'


def write_layout(bag_dir: Path, namespace: str = '/halfcar', vehicle=None) -> Path:
    """Write the layout for `vehicle`'s limits (`VehicleParams`; nominal if None) into `bag_dir`."""
    limits = dict(NOMINAL)
    if vehicle is not None:
        limits = {'deflection_limit': float(vehicle.deflection_limit),
                  'force_limit': float(vehicle.force_limit),
                  'static_load': tuple(float(v) for v in vehicle.static_tyre_load)}
    path = Path(bag_dir) / BAG_LAYOUT_NAME
    tmp = path.with_name(f'.{BAG_LAYOUT_NAME}.tmp')
    try:  # whole or not at all: a full disk leaves no half layout, no temporary file
        tmp.write_text(to_json(build_layout(namespace, **limits)), encoding='utf-8')
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


if __name__ == '__main__':  # regenerate the shipped file: python -m halfcar_bringup.report.foxglove
    LAYOUT_FILE.parent.mkdir(exist_ok=True)
    LAYOUT_FILE.write_text(to_json(build_layout()), encoding='utf-8')
    print(LAYOUT_FILE)
