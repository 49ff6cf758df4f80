"""The metrics of any bag with the SPEC topics (``halfcar metrics``), block by block.

The vehicle and the window come from the bag's metadata (`run.recorded`); a
bag from ``ros2 bag record`` has none, and the parameter file run_graph.sh
wrote for it (``--params``) gives them instead.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from halfcar_bags.reader import iter_blocks
from halfcar_plant.model import VehicleParams
from halfcar_plant.parameters import PLANT_PARAMETERS, resolve

from halfcar_bringup.metrics.accumulator import MetricsAccumulator
from halfcar_bringup.run import param_files
from halfcar_bringup.run.presets import PRESETS
from halfcar_bringup.run.recorded import recorded_plant


def _require_bag_libraries() -> None:
    """One line naming what is missing when the bag libraries are not installed."""
    try:
        import rosbags  # noqa: F401 - decoding other writers' bags needs its typestore
    except ImportError as err:
        missing = (err.name or '?').split('.')[0]
        raise ValueError(f'reading bags needs the bag libraries ({missing} is missing): '
                         'pip install rosbags mcap mcap-ros2-support zstandard') from None


def bag_metrics(bag: Path, params_file=None) -> dict[str, Any]:
    """Metrics of `bag`, judged with the vehicle and window stored in it (or the defaults).

    `params_file` (the file run_graph.sh writes) gives the vehicle, the duration, the
    road speed (energy per km) and the road preset (so its window) of a bag that does
    not carry them; without either the energy per km is nan.
    """
    _require_bag_libraries()
    recorded = recorded_plant(bag)
    names = [s.name for s in PLANT_PARAMETERS]
    plant = dict(recorded.plant)
    steady = recorded.steady_state_from
    road = recorded.preset
    duration = recorded.duration
    speed = recorded.speed
    if params_file:
        given = param_files.load_params_file(params_file)
        node = param_files.overrides_for('plant_node', given)
        plant.update(param_files.overrides_for('plant_node', given, accepted=names))
        if duration is None and node.get('duration'):   # the run's length: the same sums
            duration = float(node['duration'])
        plant = {k: v for k, v in plant.items() if k in names}   # node-only ones too
        road_node = param_files.overrides_for('road_node', given)
        if speed is None and road_node.get('speed') is not None:   # energy per km
            speed = float(road_node['speed'])
        if road is None:
            road = road_node.get('profile')
            if road in PRESETS:
                steady = PRESETS[road].steady_state_from
    values = resolve(PLANT_PARAMETERS, plant, node='plant_node')
    dt = 1.0 / values['rate_hz']
    expected = int(round(duration / dt)) if duration else None
    for samples in ([expected, None] if expected else [None]):
        acc = MetricsAccumulator(VehicleParams.from_values(values), dt,
                                 steady_state_from=steady, bump=(road == 'bump'),
                                 samples=samples, speed=speed)
        for block in iter_blocks(bag):
            acc.write_block(block)
        if acc.complete:   # else a cut-off bag: read it again without the length
            break
    if acc.result()['samples'] == 0:
        raise ValueError(f'{bag}: no complete samples of the SPEC topics')
    return acc.result()
