"""The controllers by name: their parameter tables and factories.

``halfcar run --controller NAME``, the ``NAME_node`` executables and the
embedded graph all look controllers up here, so that a controller added in
one place is available everywhere.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Mapping

from halfcar_plant.parameters import ParamSpec, resolve

from .base import PassiveController

FORCE_LIMIT = ParamSpec('force_limit', 2500.0, 'saturation of the commanded force |u| [N], eq. (10)',
                        low=0.0, high=1.0e6)

PASSIVE_PARAMETERS: tuple[ParamSpec, ...] = (FORCE_LIMIT,)


@dataclass(frozen=True)
class ControllerEntry:
    """A controller: its node name, ROS parameters and a factory from validated values."""

    name: str
    parameters: tuple[ParamSpec, ...]
    factory: Callable[[Mapping[str, Any]], Any]

    @property
    def node_name(self) -> str:
        """The ROS node (and executable) name, e.g. ``pid_node``."""
        return f'{self.name}_node'

    def create(self, overrides: Mapping[str, Any] | None = None):
        """A fresh controller with `overrides` validated against the parameter table."""
        return self.factory(resolve(self.parameters, overrides, node=self.node_name))


def _passive(values):
    return PassiveController(values['force_limit'])


CONTROLLERS: dict[str, ControllerEntry] = {
    'passive': ControllerEntry('passive', PASSIVE_PARAMETERS, _passive),
}


def get(name: str) -> ControllerEntry:
    """The entry called `name`, or a `ValueError` listing the known controllers."""
    try:
        return CONTROLLERS[name]
    except KeyError:
        raise ValueError(f'controller {name!r} is not known: expected one of '
                         f'{", ".join(CONTROLLERS)}') from None
