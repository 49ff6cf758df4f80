"""Build the road a ``road_node`` would publish from its parameter values.

`make_road` validates the values against `ROAD_PARAMETERS` (SPEC section 4);
`road_from_values` takes values already resolved (a `RunSpec`'s) and builds
the `BumpRoad`, `SineRoad` or `RandomRoad` they name.
"""

from __future__ import annotations

from typing import Any, Mapping

from halfcar_plant.parameters import resolve
from road_profile.iso8608 import RandomRoad
from road_profile.parameters import ROAD_PARAMETERS
from road_profile.shapes import BumpRoad, SineRoad

__all__ = ['make_road', 'road_from_values']


def make_road(values: Mapping[str, Any] | None = None, dt: float = 1.0e-3):
    """Build the road a ``road_node`` with these parameters would publish.

    Parameters
    ----------
    values : mapping, optional
        ``road_node`` parameter overrides (`ROAD_PARAMETERS`); the rest
        take their defaults.
    dt : float
        Sample period [s] of the caller (the plant's dt); the random road's
        grid step is ``speed * dt``.

    Returns
    -------
    BumpRoad, SineRoad or RandomRoad

    Raises
    ------
    ParameterError
        For an unknown parameter or an out-of-range value; the message names
        the parameter, the value and the allowed range.
    """
    return road_from_values(resolve(ROAD_PARAMETERS, values, node='road_node'), dt)


def road_from_values(p: Mapping[str, Any], dt: float = 1.0e-3):
    """`make_road` of values already resolved against `ROAD_PARAMETERS` (not validated again)."""
    if p['profile'] == 'bump':
        return BumpRoad(p['speed'], p['wheelbase'], p['bump_height'], p['bump_length'])
    if p['profile'] == 'sine':
        return SineRoad(p['speed'], p['wheelbase'], p['sine_amplitude'], p['sine_frequency'])
    return RandomRoad(p['speed'], p['wheelbase'], p['iso_class'], p['seed'], dt=dt)
