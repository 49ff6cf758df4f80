"""Run helpers shared by ``halfcar run``, ``compare`` and ``replay`` (none imports the CLI).

`record_run` runs a spec through the embedded graph into its sinks (the bag
writer, a `MetricsAccumulator`, a progress line) and returns the metrics
computed from the run itself: nothing reads back a bag it has just written.
`bag_metrics` measures any bag, block by block.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from halfcar_plant.model import VehicleParams
from halfcar_plant.parameters import PLANT_PARAMETERS, resolve

from halfcar_bringup.run import param_files as config
from halfcar_bringup.run.graph import BLOCK_STEPS, run_graph
from halfcar_bringup.metrics.compute import MetricsAccumulator
from halfcar_bringup.run.progress import RunProgress
from halfcar_bringup.run.spec import PRESETS, RunSpec, build


def run_metadata(spec: RunSpec) -> dict[str, str]:
    """What a bag must carry so that ``halfcar metrics`` can judge it alone."""
    plant = spec.plant_values
    scenario = spec.scenario()
    return {
        'halfcar.controller': spec.controller,
        'halfcar.road': spec.road,
        'halfcar.duration': repr(spec.resolved_duration()),
        'halfcar.plant_parameters': json.dumps(plant),
        'halfcar.road_parameters': json.dumps(spec.road_node_values),
        'halfcar.controller_parameters': json.dumps(spec.controller_params),
        'halfcar.steady_state_from': json.dumps(scenario.steady_state_from),
    }


def prepare_bag_dir(path: Path, force: bool = False) -> None:
    """Refuse (one line) a bag target that exists unless `force`; nothing is deleted here.

    The recorder writes beside the target and replaces it only once the new bag
    is finalised (`bag_dir`), so a run that fails leaves the old bag.
    """
    from halfcar_bags.target import check_target

    check_target(path, force)


def metrics_sink(spec: RunSpec, vehicle: VehicleParams, dt: float,
                 samples: int | None = None) -> MetricsAccumulator:
    """The accumulator of `spec`'s preset: steady state for the sine road, settling for the bump.

    `samples`: the run's length in steps, when known (memory then stays flat).
    """
    return MetricsAccumulator(vehicle, dt, spec.scenario().steady_state_from,
                              bump=(spec.road == 'bump'), samples=samples)


def record_run(spec: RunSpec, bag: Path | None, quiet: bool = False, should_stop=None,
               force: bool = False, live=None, block_steps: int = BLOCK_STEPS):
    """Run `spec`, recording to `bag` (None: no bag); returns (metrics, stats).

    An existing bag at `bag` is refused unless `force`, before anything runs; the bag gets
    its Foxglove layout beside it. `live`, a started `live.LiveView`, also serves the run.
    `block_steps`: steps per block handed to the sinks (larger for a study without bags).

    The metrics come from a `MetricsAccumulator` fed by the run itself.
    """
    road, plant, controller, duration, values = build(spec)
    acc = metrics_sink(spec, plant.params, plant.dt, int(round(duration / plant.dt)))
    bar = None if quiet else RunProgress(duration, bag.name if bag is not None else spec.controller)

    def run(recorder):
        try:
            return run_graph(road, plant, controller, duration, [recorder, acc, live, bar],
                             should_stop, command_timeout=values['command_timeout'],
                             block_steps=block_steps)
        finally:
            if bar is not None:
                bar.close()

    if bag is None:
        stats = run(None)
    else:
        from halfcar_bags.writer import BagRecorder
        from halfcar_bringup.report.foxglove import write_layout

        prepare_bag_dir(bag, force)
        with BagRecorder(bag, custom_data=run_metadata(spec), force=force) as recorder:
            stats = run(recorder)
        write_layout(bag, vehicle=plant.params)
    if stats.steps == 0:
        raise ValueError('the run recorded no samples')
    return acc.result(), stats


def bag_metrics(bag: Path, params_file=None) -> dict[str, Any]:
    """Metrics of a bag, judged with the vehicle and window stored in it (or the defaults).

    A bag from ``ros2 bag record`` has no halfcar metadata: `params_file` (the file
    run_graph.sh writes) gives the vehicle, the road preset and so its window.
    """
    try:
        import rosbags  # noqa: F401 - decoding other writers' bags needs its typestore

        from halfcar_bags.reader import iter_blocks, read_metadata
    except ImportError as err:
        missing = (err.name or '?').split('.')[0]
        raise ValueError(f'reading bags needs the bag libraries ({missing} is missing): '
                         'pip install rosbags mcap mcap-ros2-support zstandard') from None

    meta = read_metadata(bag) or {}
    names = [s.name for s in PLANT_PARAMETERS]
    plant = json.loads(meta.get('halfcar.plant_parameters', '{}'))
    steady = json.loads(meta.get('halfcar.steady_state_from', 'null'))
    road = meta.get('halfcar.road')
    duration = meta.get('halfcar.duration')
    if params_file:
        given = config.load_params_file(params_file)
        node = config.overrides_for('plant_node', given)
        plant.update(config.overrides_for('plant_node', given, accepted=names))
        if duration is None and node.get('duration'):   # the run's length: the same sums
            duration = repr(float(node['duration']))
        plant = {k: v for k, v in plant.items() if k in names}   # node-only ones too
        if road is None:
            road = config.overrides_for('road_node', given).get('profile')
            if road in PRESETS:
                steady = PRESETS[road].steady_state_from
    values = resolve(PLANT_PARAMETERS, plant, node='plant_node')
    dt = 1.0 / values['rate_hz']
    expected = int(round(float(duration) / dt)) if duration else None
    for samples in ([expected, None] if expected else [None]):
        acc = MetricsAccumulator(VehicleParams.from_parameters(values), dt,
                                 steady_state_from=steady, bump=(road == 'bump'),
                                 samples=samples)
        for block in iter_blocks(bag):
            acc.write_block(block)
        if acc.complete:   # else a cut-off bag: read it again without the length
            break
    if acc.result()['samples'] == 0:
        raise ValueError(f'{bag}: no complete samples of the SPEC topics')
    return acc.result()
