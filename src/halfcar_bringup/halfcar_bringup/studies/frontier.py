"""``halfcar frontier``: the comfort / road-holding / travel trade-off of each controller.

Each controller is run on one suite case (default the ISO 8608 class C road at
15 m/s, 600 s) at its default parameters and with its main gain scaled by each
of `FACTORS`; the passive car is one point.  Plotted as Wk RMS z̈c against the
RMS dynamic tyre load and against the RMS travel (`report.suite_figures`), the
curves show what each law trades; a linear full-state law (LQR) swept over its
comfort weight is the reference for what such a law can reach.  The study runs
through the suite's driver (lock, frontier.csv, ``--resume``, ``--scheduler``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from halfcar_controller import registry

from halfcar_bringup.studies import sweep
from halfcar_bringup.studies.suite import SuitePoint, SuiteStudy
from halfcar_bringup.studies.suite_cases import SuiteError

FRONTIER_CSV = 'frontier.csv'
DEFAULT_CASE = 'iso_C_15mps'
FACTORS = (0.125, 0.25, 0.5, 2.0, 4.0, 8.0)
"""Multiples of the default of each controller's main gain (the default itself is a point)."""

MAIN_GAIN = {
    'pid': 'kp',
    'ipid': 'kp',
    'mfaflc': 'eta1',
    'skyhook': 'sky_damping',
    'groundhook': 'ground_damping',
    'hybrid': 'sky_damping',
    'lqr': 'heave_weight',
    'lqg': 'heave_weight',
    'hinf': 'heave_weight',
}
"""The gain or weight each controller's frontier moves (a parameter of its registry table);
a controller not listed (or whose table lacks it) is a single point at its defaults."""

COLUMNS = ('controller', 'case', 'parameter', 'value')


def main_gain(controller: str) -> tuple[str, float] | None:
    """(``NODE.PARAM``, default) of `controller`'s main gain, or None."""
    entry = registry.get(controller)
    name = MAIN_GAIN.get(controller)
    spec = next((s for s in entry.parameters if s.name == name), None)
    if spec is None or not isinstance(spec.default, (int, float)) or not spec.default:
        return None
    return f'{entry.node_name}.{name}', float(spec.default)


@dataclass(frozen=True)
class FrontierPoint(SuitePoint):
    """A frontier run: its key is always (controller, case, parameter, value), '' for none."""

    def key(self) -> tuple[str, ...]:
        name, value = self.setting[0] if self.setting else ('', '')
        return (self.controller, self.case.name, name, sweep.format_value(value))


@dataclass(frozen=True)
class FrontierStudy(SuiteStudy):
    """The suite study of one case: each controller at its defaults and its main gain scaled."""

    columns = COLUMNS

    def points(self):
        for c in self.controllers:
            for case in self.cases:
                gain = main_gain(c)
                yield FrontierPoint(c, case, () if gain is None else (gain,))
                for f in FACTORS if gain is not None else ():
                    yield FrontierPoint(c, case, ((gain[0], gain[1] * f),))

    def __len__(self) -> int:
        return sum(1 for _ in self.points())

    def identity(self) -> dict[str, Any]:
        return {**super().identity(), 'frontier': list(FACTORS)}


def frontier_study(suite, controllers, case: str = DEFAULT_CASE, base=()) -> FrontierStudy:
    """The frontier of `controllers` on suite case `case` (passive always among them)."""
    if not controllers:
        raise SuiteError('--controllers: expected at least one controller')
    if 'passive' not in controllers:
        controllers = ('passive', *controllers)
    return FrontierStudy(suite, tuple(controllers), (suite.case(case),), tuple(base))
