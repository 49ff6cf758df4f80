"""Replaying a recorded bag (``halfcar replay``).

Closed loop: the bag's ``road/profile`` drives a fresh plant and controller,
as ``ros2 bag play`` of that topic drives the ROS graph in place of the road
node; that is a run of `RunSpec.from_bag` (`run.runner.run`).  Open loop:
the bag's plant samples are fed to a controller and its forces compared with
the bag's ``actuator/force`` (`replay_open_loop`), and `Tolerance` judges the
difference (the exit status of ``replay --open-loop`` and ``halfcar regress``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from halfcar_bringup.run.spec import RunSpec

WHEELS = ('front', 'rear')


@dataclass(frozen=True)
class Tolerance:
    """How far replayed forces may stray from the recorded ones [N], per wheel.

    `max_abs` bounds every step's difference; `rms`, when given, bounds each wheel's
    RMS difference over the run as well (a small offset held for the whole run can
    matter more than one step's rounding).  NaN is beyond any tolerance.
    """

    max_abs: float = 0.0
    """largest allowed |difference| of one step [N]"""
    rms: float | None = None
    """largest allowed RMS difference of one wheel over the run [N]; None: not checked"""

    def __post_init__(self):
        for flag, value in (('--tolerance', self.max_abs), ('--rms-tolerance', self.rms)):
            if value is not None and not (isinstance(value, (int, float))
                                          and 0.0 <= value < math.inf):
                raise ValueError(f'{flag} {value!r} is not allowed: expected a finite number '
                                 'of newtons >= 0')

    def text(self) -> str:
        """The tolerance as the command line would give it."""
        rms = '' if self.rms is None else f', RMS {self.rms:g} N'
        return f'max {self.max_abs:g} N{rms}'

    def beyond(self, report: dict[str, Any]) -> str | None:
        """One line saying how `report` (`replay_open_loop`'s) is beyond the tolerance, or None.

        The first step beyond `max_abs` (its wheel and signed difference), else the
        first wheel whose RMS difference is beyond `rms`.
        """
        k = report['first_differing_step']
        if k is not None:
            largest = max(report['max_abs_force_difference_front_N'],
                          report['max_abs_force_difference_rear_N'])
            return (f'first differing step {k} (t = {report["first_differing_t"]:.6g} s), '
                    f'{report["first_difference_wheel"]} wheel, '
                    f'{report["first_difference_N"]:+.6g} N (largest {largest:.6g} N; '
                    f'tolerance {self.max_abs:g} N)')
        if self.rms is not None:
            for wheel in WHEELS:
                rms = report[f'rms_force_difference_{wheel}_N']
                if not rms <= self.rms:
                    return (f'{wheel} wheel: RMS force difference {rms:.6g} N over '
                            f'{report["samples"]} samples (RMS tolerance {self.rms:g} N)')
        return None


def first_difference(u, recorded, tolerance: float = 0.0) -> dict[str, Any]:
    """Where forces `u` first differ from `recorded` by more than `tolerance` [N].

    Returns the step (counted from the bag's first sample), the wheel and the
    signed difference there [N], or None values when they agree everywhere.
    """
    diff = np.abs(np.asarray(u, dtype=float) - np.asarray(recorded, dtype=float))
    bad = ~(diff <= tolerance)  # NaN counts as a difference
    rows = np.flatnonzero(bad.any(axis=1))
    if rows.size == 0:
        return {'first_differing_step': None, 'first_difference_wheel': None,
                'first_difference_N': None}
    k = int(rows[0])
    wheel = int(np.flatnonzero(bad[k])[0])
    return {'first_differing_step': k, 'first_difference_wheel': WHEELS[wheel],
            'first_difference_N': float(u[k, wheel] - recorded[k, wheel])}


def replay_open_loop(spec: RunSpec, tolerance: float | Tolerance = 0.0) -> dict[str, Any]:
    """Forces of `spec`'s controller on its bag's samples against the bag's recorded forces.

    `spec` is a `RunSpec.from_bag`.  The report gives the largest and RMS differences
    [N], and the first step (from the bag's first sample) whose difference exceeds
    the tolerance's `max_abs` [N] (a number: that bound alone).
    """
    if not isinstance(tolerance, Tolerance):
        tolerance = Tolerance(tolerance)
    data = spec.recorded.data
    _, _, ctrl = spec.build()
    dt = spec.dt
    u = np.empty_like(data.force)
    for i in range(len(data)):
        u[i] = ctrl.update(data.t[i], data.measurement(i), dt)
    diff = u - data.force
    first = first_difference(u, data.force, tolerance.max_abs)
    k = first['first_differing_step']
    with np.errstate(invalid='ignore', over='ignore'):
        return {
            'samples': len(data),
            'max_abs_force_difference_front_N': float(np.max(np.abs(diff[:, 0]))),
            'max_abs_force_difference_rear_N': float(np.max(np.abs(diff[:, 1]))),
            'rms_force_difference_N': float(np.sqrt(np.mean(diff ** 2))),
            'rms_force_difference_front_N': float(np.sqrt(np.mean(diff[:, 0] ** 2))),
            'rms_force_difference_rear_N': float(np.sqrt(np.mean(diff[:, 1] ** 2))),
            'identical': bool(np.array_equal(u, data.force)),
            **first,
            'first_differing_t': None if k is None else float(data.t[k] - data.t[0]),
        }
