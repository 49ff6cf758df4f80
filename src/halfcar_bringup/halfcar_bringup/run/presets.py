"""The paper's three road cases as presets, the metrics window each implies, the mass grid."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping


@dataclass(frozen=True)
class Window:
    """How a run's metrics are windowed: a periodic road's steady state, a bump's settling."""

    steady_state_from: float | None = None
    """start of the steady-state window [s], for periodic roads"""
    bump: bool = False
    """True: the settling time after the bump is measured"""


@dataclass(frozen=True)
class Preset:
    """A road case of the paper: road_node overrides, duration and metrics window."""

    road: Mapping[str, Any]
    duration: float
    """simulated time [s]"""
    steady_state_from: float | None = None
    """start of the steady-state window [s], for periodic roads"""

    @property
    def window(self) -> Window:
        """The metrics window of the preset."""
        return Window(self.steady_state_from, self.road.get('profile') == 'bump')


PRESETS: dict[str, Preset] = {
    'bump': Preset({'profile': 'bump', 'speed': 15.0}, 3.0),
    'sine': Preset({'profile': 'sine', 'speed': 15.0}, 10.0, steady_state_from=5.0),
    'random': Preset({'profile': 'random', 'speed': 5.0, 'iso_class': 'D', 'seed': 1}, 20.0),
}
"""SPEC section 4: bump V 15 m/s 3 s; sine 10 s (steady state from 5 s); class D at 5 m/s 20 s."""

VEHICLE_GRID: tuple[dict[str, Any], ...] = tuple(
    {'sprung_mass': M, 'unsprung_mass': (mt, mt)}
    for M in (450.0, 500.0, 550.0) for mt in (27.0, 33.0))
"""The paper's mass ranges, corners of M in [450, 550] kg and m_t in [27, 33] kg, plus M = 500."""
