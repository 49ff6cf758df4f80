"""The parameters of ``road_node`` (SPEC section 4): one `ParamSpec` per road parameter.

`ROAD_PARAMETERS` chooses and shapes the road (`make_road` builds it);
`ROAD_NODE_PARAMETERS` are the plant's clock parameters the node follows.
Each description carries its unit and the paper's equation.
"""

from __future__ import annotations

from halfcar_plant.parameters import (INTEGER, PLANT_NODE_PARAMETERS, PLANT_PARAMETERS, STRING,
                                      ParamSpec)
from road_profile.iso8608 import ISO_CLASSES

__all__ = ['ROAD_PARAMETERS', 'ROAD_NODE_PARAMETERS']

ROAD_PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec('profile', 'sine', 'road profile [no unit]: bump (eq. 34), sine (eq. 35) or '
              'random (ISO 8608, eq. 36)', STRING, choices=('bump', 'sine', 'random')),
    ParamSpec('speed', 15.0, 'vehicle speed V [m/s]; the front wheel is at s = V t',
              low=0.5, high=60.0),
    ParamSpec('wheelbase', 3.0, 'axle distance a + b [m]; the rear wheel is at s = V t - '
              'wheelbase', low=0.4, high=10.0),
    ParamSpec('bump_height', 0.05, 'bump height H of eq. (34) [m]; negative gives a pothole',
              low=-0.5, high=0.5),
    ParamSpec('bump_length', 3.0, 'bump length l of eq. (34) along the road [m]',
              low=0.1, high=100.0),
    ParamSpec('sine_amplitude', 0.006, 'sine road amplitude A of eq. (35) [m]',
              low=0.0, high=0.2),
    ParamSpec('sine_frequency', 1.0, 'sine road frequency f under a wheel [Hz]; spatial '
              'wavelength V/f [m]', low=0.0, high=100.0),
    ParamSpec('iso_class', 'D', 'ISO 8608 class of the random road [no unit], A (smoothest) '
              'to H; Gd(0.1 cycle/m) = 16e-6 * 4^k [m^3] for the k-th class', STRING,
              choices=ISO_CLASSES),
    ParamSpec('seed', 1, 'seed of the random road [integer, no unit]; the same seed gives '
              'the same road', INTEGER, low=0, high=2**31 - 1),
)
"""Parameters of ``road_node`` (SPEC section 4); all read-only."""

ROAD_NODE_PARAMETERS: tuple[ParamSpec, ...] = tuple(
    s for s in PLANT_PARAMETERS + PLANT_NODE_PARAMETERS
    if s.name in ('mode', 'rate_hz', 'duration'))
"""Node-only parameters of road_node: the plant's own ``mode``, ``rate_hz`` and ``duration``
specs (the road follows the plant's clock and publishes no sample past the plant's last
step; the embedded graph takes all three from the plant)."""
