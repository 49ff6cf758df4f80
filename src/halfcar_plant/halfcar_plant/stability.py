"""Can RK4 at the plant's rate follow the car? The integrability check of plant parameters.

`check_integrable` linearises the car at rest (`model.linearised`) and refuses
parameters whose stiffest mode lies outside `RK4_MARGIN` x RK4's stability
region at dt = 1 / rate_hz, with a message that names the mode's parameters and
the rate that would do (docs/cli.md).  It sits apart from parameters.py because
it needs the model, and the model needs the parameter tables.
"""

from __future__ import annotations

import functools
import math
from typing import Any, Mapping

import numpy as np

from halfcar_plant.model import VehicleParams, linearised
from halfcar_plant.parameters import PLANT_PARAMETERS, ParameterError, resolve

__all__ = ['RK4_MARGIN', 'rk4_stability_radius', 'check_integrable']


RK4_MARGIN = 0.9
"""Share of RK4's stability radius a mode may use: lambda dt must lie in 0.9 x the region."""


@functools.lru_cache(maxsize=4096)
def rk4_stability_radius(angle: float) -> float:
    """Distance from 0 to the edge of RK4's stability region along ``exp(i angle)``.

    The region is ``|R(z)| <= 1`` with ``R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24``;
    it reaches 2.785 on the negative real axis and 2 sqrt(2) on the imaginary
    axis (docs/cli.md).  `angle` is measured from the positive real axis and
    clipped to [pi/2, pi] (a mode of the passive car does not grow).  Cached: a study builds
    the same vehicle once per task (0.6 ms of bisection per eigenvalue).
    """
    angle = min(max(abs(angle), math.pi / 2), math.pi)
    d = complex(math.cos(angle), math.sin(angle))

    def inside(r: float) -> bool:
        z = r * d
        return abs(1 + z + z * z / 2 + z ** 3 / 6 + z ** 4 / 24) <= 1.0 + 1e-12

    lo, hi = 0.0, 0.05
    while inside(hi):
        lo, hi = hi, hi + 0.05
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if inside(mid) else (lo, mid)
    return lo


def check_integrable(values: Mapping[str, Any], node: str = 'plant_node') -> None:
    """Refuse plant parameters whose stiffest mode RK4 at ``dt = 1 / rate_hz`` cannot follow.

    The car is linear but for the pitch angle's sines, so its linearisation at
    rest gives the modes exactly enough: every eigenvalue lambda of the state
    matrix must satisfy ``|lambda| dt <= RK4_MARGIN * rk4_stability_radius(arg lambda)``.
    Stiff tyres on light wheels (wheel hop sqrt((k + k_t) / m_t)) and strong
    dampers (the relative mode, about -c (1/M + 1/m_t)) are what break it.

    Raises
    ------
    ParameterError
        Naming the parameters of the offending mode, its eigenvalue, the bound
        and the smallest rate_hz that would integrate it.
    """
    v = resolve(PLANT_PARAMETERS, values, node=node)
    Mm, C, K = linearised(VehicleParams.from_values(v))
    Minv = np.linalg.inv(Mm)
    A = np.block([[np.zeros((4, 4)), np.eye(4)], [-Minv @ K, -Minv @ C]])
    lam, vec = np.linalg.eig(A)
    dt = 1.0 / v['rate_hz']
    radius = np.array([RK4_MARGIN * rk4_stability_radius(math.atan2(x.imag, x.real))
                       for x in lam])
    use = np.abs(lam) * dt / radius
    worst = int(np.argmax(use))
    if use[worst] <= 1.0:
        return
    weight = np.abs(vec[:4, worst])
    wheel = weight[2:].max() > weight[:2].max() * np.array([1.0, v['a']]).max()
    names = (('suspension_damping', 'suspension_stiffness', 'tyre_stiffness', 'unsprung_mass')
             if wheel else ('suspension_damping', 'suspension_stiffness', 'sprung_mass',
                            'pitch_inertia'))
    given = ', '.join(f'{n} = {_compact(v[n])}' for n in names)
    need = math.ceil(np.abs(lam[worst]) / radius[worst])
    what = 'a wheel mode' if wheel else 'a body mode'
    fix = (f'rate_hz >= {need}' if need <= 20000 else
           'a softer tyre or damper or a heavier wheel (rate_hz would have to exceed 20000)')
    raise ParameterError(
        f'{node}: {given} at rate_hz = {v["rate_hz"]} give {what} with '
        f'lambda = {_compact(lam[worst])} 1/s, |lambda| dt = {np.abs(lam[worst]) * dt:.3g}, '
        f'beyond the RK4 bound {radius[worst]:.3g} (0.9 x its stability radius '
        f'in that direction): expected {fix}')


def _compact(value: Any) -> str:
    if isinstance(value, complex):
        if abs(value.imag) < 1e-9 * abs(value):
            return f'{value.real:.3g}'
        return f'{value.real:.3g}{value.imag:+.3g}j'
    if isinstance(value, (tuple, list)):
        return '[' + ', '.join(f'{x:g}' for x in value) + ']'
    return f'{value:g}'
