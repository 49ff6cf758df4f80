"""Replaying a recorded bag (``halfcar replay``).

Closed loop: the bag's ``road/profile`` drives a fresh plant and controller,
as ``ros2 bag play`` of that topic drives the ROS graph in place of the road
node; that is a run of `RunSpec.from_bag` (`run.runner.run`).  Open loop:
the bag's plant samples are fed to a controller and its forces compared with
the bag's ``actuator/force`` (`replay_open_loop`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from halfcar_bringup.run.spec import RunSpec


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
    return {'first_differing_step': k, 'first_difference_wheel': ('front', 'rear')[wheel],
            'first_difference_N': float(u[k, wheel] - recorded[k, wheel])}


def replay_open_loop(spec: RunSpec, tolerance: float = 0.0) -> dict[str, Any]:
    """Forces of `spec`'s controller on its bag's samples against the bag's recorded forces.

    `spec` is a `RunSpec.from_bag`.  The report gives the largest and RMS differences
    [N], and the first step (from the bag's first sample) whose difference exceeds
    `tolerance` [N].
    """
    data = spec.recorded.data
    _, _, ctrl = spec.build()
    dt = spec.dt
    u = np.empty_like(data.force)
    for i in range(len(data)):
        u[i] = ctrl.update(data.t[i], data.measurement(i), dt)
    diff = u - data.force
    return {
        'samples': len(data),
        'max_abs_force_difference_front_N': float(np.max(np.abs(diff[:, 0]))),
        'max_abs_force_difference_rear_N': float(np.max(np.abs(diff[:, 1]))),
        'rms_force_difference_N': float(np.sqrt(np.mean(diff ** 2))),
        'identical': bool(np.array_equal(u, data.force)),
        **first_difference(u, data.force, tolerance),
    }
