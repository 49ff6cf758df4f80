"""The frozen benchmark suite: its cases, the file that holds them, and that file's hash.

A suite is a YAML file shipped with the package (``suites/halfcar-suite-v1.yaml``):
a name, a version and a list of cases, each a road, a car, a duration and a
metrics window, grouped in families.  `generate_v1` wrote that file and a test
checks the file is still exactly what it writes, so the file is the definition
and the generator its derivation (docs/suite.md).  Every result carries
`Suite.tag`, the name, version and the first 12 hex digits of the file's SHA-256.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
import yaml

from halfcar_plant.model import VehicleParams

from halfcar_bringup.run.presets import PRESETS, VEHICLE_GRID, Window
from halfcar_bringup.run.spec import RunSpec, Sources
from halfcar_bringup.studies.frequency import body_frequencies, invariant_frequencies, tone_speed

SUITES = Path(__file__).resolve().parent.parent / 'suites'
DEFAULT_SUITE = SUITES / 'halfcar-suite-v1.yaml'

FR_AMPLITUDE = 0.002
"""Road amplitude [m] of the frequency-response cases: small (linear range, no saturation)."""
FR_BAND = (0.5, 25.0)
"""Frequency band [Hz] of the frequency-response cases."""
FR_POINTS = 20
"""Log-spaced frequencies across `FR_BAND`, besides the invariant frequencies."""


class SuiteError(ValueError):
    """A suite file or a selection that cannot be used (one line for the user)."""


@dataclass(frozen=True)
class Case:
    """One case of the suite: what `halfcar run --case NAME` runs."""

    name: str
    family: str
    road: Mapping[str, Any]
    """road_node parameters (profile, speed, ...); the rest take road_node's defaults"""
    duration: float
    """simulated time [s]"""
    plant: Mapping[str, Any] = field(default_factory=dict)
    """plant_node parameters of the car (empty: the paper's car)"""
    steady_state_from: float | None = None
    bump: bool = False
    tone_hz: float | None = None
    """frequency-response cases: the excitation frequency [Hz] under both wheels"""
    tone_input: str | None = None
    """frequency-response cases: 'heave' (wheels in phase) or 'pitch' (in anti-phase)"""

    @property
    def preset(self) -> str:
        """The road preset whose road kind this case drives (its defaults underlie the case)."""
        return {'bump': 'bump', 'sine': 'sine', 'random': 'random'}[self.road['profile']]

    @property
    def window(self) -> Window:
        return Window(self.steady_state_from, self.bump)

    def spec(self, controller: str, sources: Sources = ()) -> RunSpec:
        """The run of `controller` on this case; `sources` may set the controller's node only."""
        for source in sources:
            for node in source:
                if node in ('plant_node', 'road_node'):
                    raise SuiteError(f'{node}: the suite fixes the road and the car of every '
                                     'case; --params/--set may give controller parameters only')
        spec = RunSpec.from_sources(controller, self.preset, self.duration,
                                    [*sources, {'road_node': dict(self.road),
                                                'plant_node': dict(self.plant)}])
        return replace(spec, window=self.window)

    def to_yaml(self) -> dict[str, Any]:
        d: dict[str, Any] = {'name': self.name, 'family': self.family, 'road': dict(self.road),
                             'duration': self.duration}
        if self.plant:
            d['plant'] = {k: (list(v) if isinstance(v, tuple) else v)
                          for k, v in self.plant.items()}
        for key in ('steady_state_from', 'tone_hz', 'tone_input'):
            if getattr(self, key) is not None:
                d[key] = getattr(self, key)
        if self.bump:
            d['bump'] = True
        return d


_CASE_KEYS = {'name', 'family', 'road', 'duration', 'plant', 'steady_state_from', 'bump',
              'tone_hz', 'tone_input'}


@dataclass(frozen=True)
class Suite:
    """A loaded suite file: its cases in file order, and its identity."""

    name: str
    version: int
    cases: tuple[Case, ...]
    sha256: str
    path: Path

    @property
    def tag(self) -> str:
        """``name-vN@hash12``: what every result of this suite carries."""
        return f'{self.name}-v{self.version}@{self.sha256[:12]}'

    @property
    def families(self) -> tuple[str, ...]:
        return tuple(dict.fromkeys(c.family for c in self.cases))

    def select(self, families: Sequence[str] | None = None,
               cases: Sequence[str] | None = None) -> tuple[Case, ...]:
        """The cases of `families` and/or named `cases` (both None: every case)."""
        if not families and not cases:
            return self.cases
        by_name = {c.name: c for c in self.cases}
        for f in families or ():
            if f not in self.families:
                raise SuiteError(f'--family {f!r} is not in {self.tag}: expected one of '
                                 f'{", ".join(self.families)}')
        for n in cases or ():
            if n not in by_name:
                raise SuiteError(f'--case {n!r} is not in {self.tag}: `halfcar suite --list` '
                                 'shows the cases')
        chosen = set(cases or ())
        return tuple(c for c in self.cases if c.family in (families or ()) or c.name in chosen)

    def case(self, name: str) -> Case:
        return self.select(cases=[name])[0]


def load_suite(path: Path | str | None = None) -> Suite:
    """Read and check a suite file (default: the shipped v1)."""
    path = Path(path) if path is not None else DEFAULT_SUITE
    try:
        raw = path.read_bytes()
        doc = yaml.safe_load(raw)
    except (OSError, yaml.YAMLError) as err:
        raise SuiteError(f'{path}: cannot read the suite ({err})') from None
    if not isinstance(doc, dict) or not isinstance(doc.get('cases'), list) \
            or not isinstance(doc.get('suite'), str) or not isinstance(doc.get('version'), int):
        raise SuiteError(f'{path}: expected a mapping with suite (a name), version (an '
                         'integer) and cases (a list)')
    cases = []
    required = {'name', 'family', 'road', 'duration'}
    optional = ', '.join(sorted(_CASE_KEYS - required))
    for i, c in enumerate(doc['cases']):
        if not isinstance(c, dict) or not required <= set(c) or set(c) - _CASE_KEYS:
            raise SuiteError(f'{path}: case {i + 1}: expected the keys name, family, road, '
                             f'duration and optionally {optional}')
        plant = {k: (tuple(v) if isinstance(v, list) else v)
                 for k, v in (c.get('plant') or {}).items()}
        cases.append(Case(c['name'], c['family'], dict(c['road']), float(c['duration']), plant,
                          c.get('steady_state_from'), bool(c.get('bump', False)),
                          c.get('tone_hz'), c.get('tone_input')))
    names = [c.name for c in cases]
    if len(set(names)) != len(names):
        raise SuiteError(f'{path}: case names must be unique')
    return Suite(doc['suite'], doc['version'], tuple(cases), hashlib.sha256(raw).hexdigest(),
                 path)


# -- the v1 suite, derived (docs/suite.md) ------------------------------------------------------

ISO_CLASSES = ('A', 'B', 'C', 'D', 'E')
ISO_SPEEDS = (5.0, 15.0, 30.0)
"""[m/s]: 18, 54 and 108 km/h."""
LONG_DRIVE = 600.0
"""[s]: the random-road drives, long enough for their peaks to be extremes of a long drive."""


def _tone_case(f: float, tone_input: str, wheelbase: float) -> Case:
    v = tone_speed(f, wheelbase, tone_input)
    delay = wheelbase / v
    settle = delay + 4.0                                  # the rear wheel on the sine, then 4 s
    periods = math.ceil(max(2.0 * f, 4.0))                # >= 2 s and >= 4 periods measured
    start = math.ceil(settle * 1000.0) / 1000.0
    duration = start + math.ceil(periods / f * 1000.0) / 1000.0
    return Case(f'fr_{tone_input}_{f:.3f}hz', 'frequency',
                {'profile': 'sine', 'speed': round(v, 9), 'sine_amplitude': FR_AMPLITUDE,
                 'sine_frequency': round(f, 6)},
                round(duration, 3), steady_state_from=round(start, 3), tone_hz=round(f, 6),
                tone_input=tone_input)


def generate_v1() -> dict[str, Any]:
    """The v1 suite as the mapping its YAML file holds (docs/suite.md gives the reasons)."""
    car = VehicleParams()
    wheelbase = float(car.a + car.b)
    cases: list[Case] = []
    for name in ('bump', 'sine', 'random'):
        pr = PRESETS[name]
        cases.append(Case(f'paper_{name}', 'paper', dict(pr.road), pr.duration,
                          steady_state_from=pr.steady_state_from, bump=name == 'bump'))
    seed = 100
    for cls in ISO_CLASSES:
        for v in ISO_SPEEDS:
            seed += 1
            cases.append(Case(f'iso_{cls}_{v:g}mps', 'iso8608',
                              {'profile': 'random', 'iso_class': cls, 'speed': v, 'seed': seed},
                              LONG_DRIVE))
    pothole = {'profile': 'bump', 'speed': 10.0, 'bump_height': -0.04, 'bump_length': 1.0}
    cases.append(Case('pothole', 'shapes', pothole, 3.0, bump=True))
    body = body_frequencies(car)
    hop = invariant_frequencies(car)['wheel_hop']
    for label, f in (('heave', body['heave']), ('pitch', body['pitch']), ('wheel_hop', hop)):
        cases.append(Case(f'resonance_{label}', 'shapes',
                          {'profile': 'sine', 'speed': 15.0, 'sine_frequency': round(f, 6)},
                          10.0, steady_state_from=5.0))
    for i, grid in enumerate(VEHICLE_GRID):
        plant = {k: (list(v) if isinstance(v, tuple) else v) for k, v in grid.items()}
        label = f'car{i + 1}_M{grid["sprung_mass"]:g}_mt{grid["unsprung_mass"][0]:g}'
        for name in ('bump', 'sine'):
            pr = PRESETS[name]
            cases.append(Case(f'{label}_{name}', 'cars', dict(pr.road), pr.duration, plant,
                              pr.steady_state_from, bump=name == 'bump'))
        cases.append(Case(f'{label}_pothole', 'cars', pothole, 3.0, plant, bump=True))
        cases.append(Case(f'{label}_random_long', 'cars', dict(PRESETS['random'].road),
                          LONG_DRIVE, plant))
    inv = invariant_frequencies(car)
    grid_f = np.geomspace(*FR_BAND, FR_POINTS)
    for tone_input, extra in (('heave', (inv['travel_heave'], body['heave'])),
                              ('pitch', (inv['travel_pitch'], body['pitch']))):
        for f in sorted({*(round(float(x), 6) for x in (*grid_f, inv['wheel_hop'], *extra))}):
            cases.append(_tone_case(f, tone_input, wheelbase))
    return {'suite': 'halfcar-suite', 'version': 1,
            'description': 'The halfcar benchmark suite, version 1 (docs/suite.md). Frozen: '
                           'a change is a new version.',
            'cases': [c.to_yaml() for c in cases]}


def suite_yaml(doc: Mapping[str, Any]) -> str:
    """The text of a suite file (block style, keys in the generator's order)."""
    return yaml.safe_dump(dict(doc), sort_keys=False, default_flow_style=None, width=100)
