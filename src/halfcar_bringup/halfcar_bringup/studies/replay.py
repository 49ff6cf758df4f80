"""Replaying a recorded bag (``halfcar replay``).

Closed loop: the bag's ``road/profile`` drives a fresh plant and controller,
as ``ros2 bag play`` of that topic drives the ROS graph in place of the road
node; that is a run of `RunSpec.from_bag` (`run.runner.run`).  Open loop:
the bag's plant samples are fed to a controller and its forces compared with
the bag's ``actuator/force`` (`replay_open_loop`), and `Tolerance` judges the
difference (the exit status of ``replay --open-loop`` and ``halfcar regress``).
A bag whose samples hold a non-finite value the replay reads (a measurement or a
recorded force) cannot be judged: the report counts them and names the first,
and `Tolerance.beyond` fails it whatever the forces.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from halfcar_plant.topics import FIELDS

from halfcar_bringup.run.spec import RunSpec

WHEELS = ('front', 'rear')

READ = ('corner_pos', 'corner_vel', 'corner_acc', 'deflection', 'deflection_rate', 'force')
"""The `RunData` fields an open-loop replay reads: the controller's inputs and the forces."""

_SIGNAL = {source: f'{topic} {array}' for topic, f in reversed(FIELDS.items())
           for array, source in zip(f.arrays, f.sources)}
"""`RunData` field -> the topic and message array that carry it (``body/corners position``)."""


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
        bad = report.get('nonfinite_samples')
        if bad:
            return (f"not comparable: the bag's sample {report['first_nonfinite_step']} "
                    f"(t = {report['first_nonfinite_t']:.6g} s) of "
                    f"{report['first_nonfinite_signal']} is not finite ({bad} of "
                    f"{report['samples']} samples hold a non-finite value the replay reads)")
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


def first_nonfinite(data) -> dict[str, Any]:
    """How many samples of `data` hold a non-finite value in a field of `READ`, and the first.

    The step is counted from the bag's first sample, its time from the first sample's
    stamp; the signal is the topic, array and wheel (``body/corners position[front]``).
    """
    n = len(data)
    rows = np.zeros(n, dtype=bool)
    first = None
    for name in READ:
        bad = ~np.isfinite(np.asarray(getattr(data, name), dtype=float).reshape(n, -1))
        hit = bad.any(axis=1)
        rows |= hit
        if hit.any():
            k = int(np.argmax(hit))
            if first is None or k < first[0]:
                first = (k, f'{_SIGNAL[name]}[{WHEELS[int(np.argmax(bad[k]))]}]')
    if first is None:
        return {'nonfinite_samples': 0, 'first_nonfinite_step': None,
                'first_nonfinite_t': None, 'first_nonfinite_signal': None}
    return {'nonfinite_samples': int(np.count_nonzero(rows)), 'first_nonfinite_step': first[0],
            'first_nonfinite_t': float(data.t[first[0]] - data.t[0]),
            'first_nonfinite_signal': first[1]}


def replay_open_loop(spec: RunSpec, tolerance: float | Tolerance = 0.0) -> dict[str, Any]:
    """Forces of `spec`'s controller on its bag's samples against the bag's recorded forces.

    `spec` is a `RunSpec.from_bag`.  The report gives the largest and RMS differences
    [N], the first step (from the bag's first sample) whose difference exceeds the
    tolerance's `max_abs` [N] (a number: that bound alone), and the bag's samples with
    a non-finite value the replay reads (`first_nonfinite`).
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
            **first_nonfinite(data),
        }
