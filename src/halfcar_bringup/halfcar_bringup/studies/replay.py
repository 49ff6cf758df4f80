"""Replaying a recorded bag into the graph (``halfcar replay``).

Closed loop: the bag's ``road/profile`` drives a fresh plant and controller,
as ``ros2 bag play`` of that topic drives the ROS graph in place of the road
node.  Open loop: the bag's plant samples are fed to a controller and its
forces compared with the bag's ``actuator/force``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from halfcar_controller import registry
from halfcar_plant.model import VehicleParams
from halfcar_plant.parameters import PLANT_PARAMETERS, resolve
from halfcar_plant.plant import Plant
from road_profile.tabulated import TabulatedRoad

from halfcar_bringup.run import param_files as config
from halfcar_bags.reader import read_bag, read_metadata
from halfcar_bags.writer import BagRecorder
from halfcar_bringup.run.graph import run_graph
from halfcar_bringup.run.spec import RunSpec
from halfcar_bringup.report.foxglove import write_layout
from halfcar_bringup.run.progress import RunProgress


def _plant_values(bag: Path, sources) -> dict[str, Any]:
    meta = read_metadata(bag) or {}
    recorded = json.loads(meta.get('halfcar.plant_parameters', '{}'))
    overrides = config.overrides_for('plant_node', *sources,
                                     accepted=[s.name for s in PLANT_PARAMETERS])
    return resolve(PLANT_PARAMETERS, {**recorded, **overrides}, node='plant_node')


def _controller(name: str, sources, force_limit: float):
    entry = registry.get(name)
    overrides = config.overrides_for(entry.node_name, *sources,
                                     accepted=[s.name for s in entry.parameters])
    return entry.create({'force_limit': force_limit, **overrides})


def replay_closed_loop(bag: Path, controller: str, sources, out: Path, should_stop=None,
                       force: bool = False, sink=None, quiet: bool = True):
    """Drive plant + `controller` with the road of `bag`; record to `out`.

    A road sample with a non-finite value is rejected and counted, and the
    previous sample is held in its place (as plant_node does with a lost one).
    `sink` (e.g. a `live.LiveView`) gets every step too; the run's Foxglove
    layout is written into `out`; without `quiet`, progress goes to stderr.

    Returns
    -------
    metrics : dict
        The metrics of the new bag.
    rejected : int
        Road samples rejected as non-finite.
    stats : GraphStats
        Steps run, and whether a signal ended the replay early.
    """
    from halfcar_bringup.run.runner import metrics_sink, prepare_bag_dir

    run = _samples(bag)
    values = _plant_values(bag, sources)
    dt = 1.0 / values['rate_hz']
    finite = np.isfinite(run.road).all(axis=1) & np.isfinite(run.road_rate).all(axis=1)
    if not finite[0]:
        raise ValueError(f'{bag}: the first road/profile sample is not finite: nothing to hold')
    t = run.t - run.t[0]  # a ros2 bag may not start at 0
    road = TabulatedRoad(t[finite], run.road[finite], run.road_rate[finite])
    plant = Plant(VehicleParams.from_parameters(values), dt=dt)
    ctrl = _controller(controller, sources, values['force_limit'])
    meta = dict(read_metadata(bag) or {})
    meta.update({'halfcar.controller': controller, 'halfcar.replayed_from': str(bag),
                 'halfcar.plant_parameters': json.dumps(values)})
    prepare_bag_dir(out, force)
    duration = run.t[-1] - run.t[0] + dt
    acc = metrics_sink(RunSpec(controller, meta.get('halfcar.road', 'random')), plant.params, dt,
                       int(round(duration / dt)))
    bar = None if quiet else RunProgress(duration, out.name)
    with BagRecorder(out, custom_data=meta, force=force) as recorder:
        try:
            stats = run_graph(road, plant, ctrl, duration, [recorder, acc, sink, bar], should_stop,
                              command_timeout=values['command_timeout'])
        finally:
            if bar is not None:
                bar.close()
    write_layout(out, vehicle=plant.params)
    return acc.result(), int(np.count_nonzero(~finite)), stats


def _samples(bag: Path):
    run = read_bag(bag)
    if len(run) == 0:
        raise ValueError(f'{bag}: no complete samples of the SPEC topics to replay')
    return run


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


def replay_open_loop(bag: Path, controller: str, sources,
                     tolerance: float = 0.0) -> dict[str, Any]:
    """Forces of `controller` on the bag's samples against the bag's recorded forces.

    The report gives the largest and RMS differences [N], and the first step
    (from the bag's first sample) whose difference exceeds `tolerance` [N].
    """
    run = _samples(bag)
    values = _plant_values(bag, sources)
    dt = 1.0 / values['rate_hz']
    ctrl = _controller(controller, sources, values['force_limit'])
    u = np.empty_like(run.force)
    for i in range(len(run)):
        u[i] = ctrl.update(run.t[i], run.measurement(i), dt)
    diff = u - run.force
    return {
        'samples': len(run),
        'max_abs_force_difference_front_N': float(np.max(np.abs(diff[:, 0]))),
        'max_abs_force_difference_rear_N': float(np.max(np.abs(diff[:, 1]))),
        'rms_force_difference_N': float(np.sqrt(np.mean(diff ** 2))),
        'identical': bool(np.array_equal(u, run.force)),
        **first_difference(u, run.force, tolerance),
    }
