"""What a recorded bag brings to a run: its metadata and plant parameters, and its road.

The one reader of a bag's halfcar metadata (``halfcar replay`` and
``halfcar metrics``): `recorded_plant` parses it once; `Recording` adds the
bag's samples and the road they drive a replay with.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from halfcar_bags.reader import read_bag, read_metadata
from halfcar_plant.parameters import PLANT_PARAMETERS, resolve
from halfcar_plant.rundata import RunData
from road_profile.tabulated import TabulatedRoad


@dataclass(frozen=True)
class RecordedPlant:
    """A bag's halfcar metadata and the plant parameters stored in it."""

    bag: Path
    metadata: dict[str, str]
    """the bag's ``custom_data`` ({} for a bag of another writer)"""
    plant: dict[str, Any]
    """the plant_node parameters the run had ({} when the bag does not say)"""
    preset: str | None
    """the road preset the run had (``halfcar.road``), None when the bag does not say"""

    @property
    def steady_state_from(self) -> float | None:
        """The start of the run's steady-state window [s], as recorded."""
        return json.loads(self.metadata.get('halfcar.steady_state_from', 'null'))

    @property
    def duration(self) -> float | None:
        """The run's duration [s], as recorded."""
        d = self.metadata.get('halfcar.duration')
        return float(d) if d else None

    @property
    def speed(self) -> float | None:
        """The road speed V [m/s] the run drove at, as recorded."""
        return recorded_speed(self.metadata)


def recorded_speed(metadata) -> float | None:
    """``speed`` of a bag's ``halfcar.road_parameters`` [m/s]; None when it does not say."""
    try:
        speed = json.loads(metadata.get('halfcar.road_parameters', '{}')).get('speed')
        return float(speed) if speed is not None else None
    except (ValueError, TypeError, AttributeError):
        return None


def recorded_plant(bag: Path) -> RecordedPlant:
    """Read `bag`'s metadata; refuse (one line) plant parameters that are not usable."""
    meta = dict(read_metadata(bag) or {})
    try:
        plant = json.loads(meta.get('halfcar.plant_parameters', '{}'))
        if not isinstance(plant, dict):
            raise ValueError('not a mapping')
        resolve(PLANT_PARAMETERS, plant, node='plant_node')
    except (ValueError, TypeError) as err:
        raise ValueError(f'{bag}: the plant parameters in its metadata are not usable '
                         f'({" ".join(str(err).split())[:120]})') from None
    return RecordedPlant(Path(bag), meta, plant, meta.get('halfcar.road'))


@dataclass(frozen=True)
class Recording:
    """A bag's samples, and the road a replay takes from them (``road/profile``).

    A road sample with a non-finite value is rejected, counted in `rejected`, and
    the previous sample is held in its place (as plant_node does with a lost one).
    """

    bag: Path
    metadata: dict[str, str]
    data: RunData
    road: TabulatedRoad
    rejected: int

    @classmethod
    def read(cls, recorded: RecordedPlant) -> 'Recording':
        """The samples of `recorded`'s bag; refuses a bag with nothing to replay."""
        bag = recorded.bag
        data = read_bag(bag)
        if len(data) == 0:
            raise ValueError(f'{bag}: no complete samples of the SPEC topics to replay')
        finite = np.isfinite(data.road).all(axis=1) & np.isfinite(data.road_rate).all(axis=1)
        if not finite[0]:
            raise ValueError(f'{bag}: the first road/profile sample is not finite: '
                             'nothing to hold')
        t = data.t - data.t[0]  # a ros2 bag may not start at 0
        road = TabulatedRoad(t[finite], data.road[finite], data.road_rate[finite])
        return cls(bag, recorded.metadata, data, road, int(np.count_nonzero(~finite)))

    def duration(self, dt: float) -> float:
        """The replay's duration [s]: the bag's samples, each `dt` long."""
        return float(self.data.t[-1] - self.data.t[0] + dt)
