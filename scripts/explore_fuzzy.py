"""Explore MFAFLC's adaptive fuzzy compensator: what the fuzzy part buys, and the limits.

    python scripts/explore_fuzzy.py [name=value ...]

For the given MFAFLC parameters (the registry's defaults otherwise) prints, on the nominal car,
the sine's steady-state peak pitch rate, the bump's RMS heave acceleration and settling time and
the random road's RMS heave acceleration for seeds 1-5, each with the fuzzy part on and off
(gamma = 0, theta(0) = 0), then the worst tyre-load ratio, deflection ratio and peak ratios
against the passive car over the six grid cars (random: every seed).  docs/controllers.md
section 5.5 keeps what it found.
"""

from __future__ import annotations

import sys

import numpy as np

from halfcar_bringup.metrics.compute import compute_metrics
from halfcar_bringup.run.presets import PRESETS, VEHICLE_GRID
from halfcar_bringup.run.runner import Sinks, run
from halfcar_bringup.run.spec import RunSpec
from halfcar_plant.model import VehicleParams

SEEDS = (1, 2, 3, 4, 5)
CARS = ({},) + tuple(dict(v) for v in VEHICLE_GRID)


def _parse(arg: str):
    name, value = arg.split('=', 1)
    for cast in (int, float):
        try:
            return name, cast(value)
        except ValueError:
            pass
    return name, {'true': True, 'false': False}.get(value.lower(), value)


def metrics(controller, road, params, cars=CARS, seeds=None):
    """compute_metrics of every (car, seed) column of one batch."""
    cols = [(c, s) for c in cars for s in (seeds or (None,))]
    out = []
    for car, seed in cols:
        spec = RunSpec.from_sources(controller, road, plant=car,
                                    road_params={} if seed is None else {'seed': seed},
                                    controller_params=params)
        col = run(spec, Sinks(keep_data=True)).data
        out.append(compute_metrics(col, VehicleParams.from_parameters(car),
                                   steady_state_from=PRESETS[road].steady_state_from,
                                   bump=(road == 'bump')))
    return out


def report(params: dict) -> dict:
    """The figures of the module docstring for `params`, as a dict (also printed)."""
    off = {**params, 'gamma': 0.0}
    res = {}
    for road, key, seeds in (('sine', 'ss_pitch_rate_peak_degps', None),
                             ('bump', 'heave_acc_rms_mps2', None),
                             ('random', 'heave_acc_rms_mps2', SEEDS)):
        on_m = metrics('mfaflc', road, params, cars=({},), seeds=seeds)
        off_m = metrics('mfaflc', road, off, cars=({},), seeds=seeds)
        on = np.array([m[key] for m in on_m])
        of = np.array([m[key] for m in off_m])
        res[road] = (on, of)
        line = ' '.join(f'{a:.4f}/{b:.4f} ({100 * (b / a - 1):+.1f}%)' for a, b in zip(on, of))
        extra = ''
        if road == 'bump':
            extra = (f"  settling {on_m[0]['settling_time_s']:.3f} s "
                     f"(off {off_m[0]['settling_time_s']:.3f})")
        print(f'{road:6s} {key} on/off: {line}{extra}')
    worst = {}
    for road in ('sine', 'bump', 'random'):
        seeds = SEEDS if road == 'random' else None
        mf = metrics('mfaflc', road, params, seeds=seeds)
        pas = metrics('passive', road, {}, seeds=seeds)
        tyre = max(max(m['tyre_load_ratio_front'], m['tyre_load_ratio_rear']) for m in mf)
        defl = max(max(m['deflection_ratio_front'], m['deflection_ratio_rear']) for m in mf)
        peaks = max(m[k] / p[k] for m, p in zip(mf, pas)
                    for k in ('heave_acc_peak_mps2', 'pitch_acc_peak_radps2'))
        worst[road] = (tyre, defl, peaks)
        print(f'{road:6s} grid worst: tyre load {tyre:.3f}, deflection {defl:.3f}, '
              f'peak / passive {peaks:.3f}')
    res['worst'] = worst
    return res


if __name__ == '__main__':
    report(dict(_parse(a) for a in sys.argv[1:]))
