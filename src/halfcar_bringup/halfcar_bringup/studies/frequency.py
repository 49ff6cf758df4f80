"""The half-car's characteristic frequencies and the passive car's linear frequency response.

The suite's frequency-response cases are sine roads met by both wheels in
phase ('heave' input) or in anti-phase ('pitch' input): `tone_speed` picks the
speed that makes the wheelbase delay a whole (or half-odd) number of periods.
`invariant_frequencies` are where an actuator between body and wheel cannot
change a response (the invariant points, docs/suite.md), `body_frequencies`
the passive body modes, `passive_response` the linearised passive car's gains
and `closed_loop_response` those of a state feedback (LQR's), drawn beside the
simulated points.
"""

from __future__ import annotations

import math

import numpy as np

from halfcar_controller import registry
from halfcar_controller.linear_model import FORCE, ROAD, linear_halfcar
from halfcar_controller.lqr import lqr_gain
from halfcar_plant.model import VehicleParams, linearised
from halfcar_plant.parameters import resolve

MAX_SPEED = 60.0
"""road_node.speed's upper bound [m/s] (ROAD_PARAMETERS)."""


def invariant_frequencies(p: VehicleParams | None = None) -> dict[str, float]:
    """The frequencies [Hz] at which an actuator between body and wheel cannot change a response.

    ``wheel_hop``: sqrt(k_t / m_t), where the body's heave and pitch accelerations are fixed by
    the road whatever the suspension force (front; the rear is the same on the paper's car).
    ``travel_heave`` / ``travel_pitch``: sqrt(k_t / (m_s + m_t)) with the per-corner sprung mass
    of the heave mode (M b / (a + b) at the front) and of the pitch mode (J / (a (a + b))),
    where the suspension travel is fixed for corner-symmetric forces (docs/suite.md).
    """
    p = p or VehicleParams()
    kt, mt = float(p.kt[0]), float(p.mt[0])
    a, b, M, J = float(p.a), float(p.b), float(p.M), float(p.J)
    two_pi = 2.0 * math.pi
    return {'wheel_hop': math.sqrt(kt / mt) / two_pi,
            'travel_heave': math.sqrt(kt / (M * b / (a + b) + mt)) / two_pi,
            'travel_pitch': math.sqrt(kt / (J / (a * (a + b)) + mt)) / two_pi}


def body_frequencies(p: VehicleParams | None = None) -> dict[str, float]:
    """Undamped natural frequencies [Hz] of the body's heave and pitch modes of the passive car.

    Per corner the suspension and tyre springs in series, ``k_e = k k_t / (k + k_t)``:
    heave ``sqrt(2 k_e / M)``, pitch ``sqrt(k_e (a^2 + b^2) / J)`` (exact for a = b, k front =
    rear, as on the paper's car).
    """
    p = p or VehicleParams()
    k, kt = float(p.k[0]), float(p.kt[0])
    ke = k * kt / (k + kt)
    a, b, M, J = float(p.a), float(p.b), float(p.M), float(p.J)
    return {'heave': math.sqrt(2.0 * ke / M) / (2.0 * math.pi),
            'pitch': math.sqrt(ke * (a * a + b * b) / J) / (2.0 * math.pi)}


def tone_speed(f: float, wheelbase: float, tone_input: str) -> float:
    """The speed [m/s] at which a sine road of temporal frequency `f` meets the rear wheel in
    phase ('heave': the delay wheelbase / V is n whole periods) or in anti-phase ('pitch':
    n + 1/2 periods), with the smallest n that keeps V <= `MAX_SPEED`."""
    half = 0.5 if tone_input == 'pitch' else 0.0
    n = max(1.0 - 2.0 * half, math.ceil(wheelbase * f / MAX_SPEED - half))
    return wheelbase * f / (n + half)


def passive_response(f, tone_input: str, p: VehicleParams | None = None,
                     dt: float | None = None) -> dict[str, np.ndarray]:
    """Gains of the passive car linearised at rest, per metre of road amplitude, at `f` [Hz].

    ``(-w^2 M + i w C + K) q = E z0h`` with ``z0 = [1, 1]`` ('heave') or ``[1, -1]``
    ('pitch') and E the tyre stiffnesses on the wheel coordinates (`model.linearised`).
    With `dt` the road is held over each step, as the plant holds it (SPEC section 3): the
    car then feels ``z0h = z0 sinc(w dt / 2) exp(-i w dt / 2)``, the zero-order hold to first
    order, while the tyre load is measured against the sample z0 itself.  Keys as the suite's
    tone fit: heave_acc, pitch_acc, deflection_front/_rear, tyre_load_front/_rear.
    """
    p = p or VehicleParams()
    Mm, C, K = linearised(p)
    a, b = float(p.a), float(p.b)
    z0 = np.array([1.0, 1.0 if tone_input == 'heave' else -1.0])
    E = np.zeros((4, 2))
    E[2, 0], E[3, 1] = p.kt[0], p.kt[1]
    out: dict[str, list[float]] = {k: [] for k in ('heave_acc', 'pitch_acc', 'deflection_front',
                                                  'deflection_rear', 'tyre_load_front',
                                                  'tyre_load_rear')}
    for fi in np.atleast_1d(np.asarray(f, dtype=float)):
        w = 2.0 * math.pi * fi
        hold = 1.0 if dt is None else np.sinc(w * dt / (2.0 * math.pi)) * np.exp(-0.5j * w * dt)
        q = np.linalg.solve(-w * w * Mm + 1j * w * C + K, E @ (z0 * hold))
        out['heave_acc'].append(abs(w * w * q[0]))
        out['pitch_acc'].append(abs(w * w * q[1]))
        out['deflection_front'].append(abs(q[0] + a * q[1] - q[2]))
        out['deflection_rear'].append(abs(q[0] - b * q[1] - q[3]))
        out['tyre_load_front'].append(abs(p.kt[0] * (q[2] - z0[0])))
        out['tyre_load_rear'].append(abs(p.kt[1] * (q[3] - z0[1])))
    return {k: np.asarray(v) for k, v in out.items()}


def closed_loop_response(f, tone_input: str, K=None, p: VehicleParams | None = None,
                         dt: float | None = None) -> dict[str, np.ndarray]:
    """The gains of `passive_response` for the linearised car under a state feedback
    ``u = -K x`` (K (2, 8) on the plant's state, e.g. LQR's; None: the passive car).

    Built on `halfcar_controller.linear_model`: ``x' = (A - Bu K) x + Bz z0h``, outputs
    ``(C - Du K) x + Dz z0`` (the road in a tyre load is the sample itself, as in
    `passive_response`), so with K = None it is `passive_response` in state-space form.
    """
    p = p or VehicleParams()
    car = linear_halfcar(p)
    A, Bu, Bz = car.A, car.B[:, list(FORCE)], car.B[:, list(ROAD)]
    C, Du, Dz = car.C, car.D[:, list(FORCE)], car.D[:, list(ROAD)]
    if K is not None:
        A, C = A - Bu @ K, C - Du @ K
    z0 = np.array([1.0, 1.0 if tone_input == 'heave' else -1.0])
    rows = {'heave_acc': 0, 'pitch_acc': 1, 'deflection_front': 8, 'deflection_rear': 9,
            'tyre_load_front': 14, 'tyre_load_rear': 15}
    out: dict[str, list[float]] = {k: [] for k in rows}
    eye = np.eye(A.shape[0])
    for fi in np.atleast_1d(np.asarray(f, dtype=float)):
        w = 2.0 * math.pi * fi
        hold = 1.0 if dt is None else np.sinc(w * dt / (2.0 * math.pi)) * np.exp(-0.5j * w * dt)
        x = np.linalg.solve(1j * w * eye - A, Bz @ (z0 * hold))
        y = C @ x + Dz @ z0 * np.where(np.arange(len(C)) >= 12, 1.0, hold)
        for k, r in rows.items():
            out[k].append(abs(y[r]))
    return {k: np.asarray(v) for k, v in out.items()}


def lqr_feedback(p: VehicleParams | None = None) -> np.ndarray:
    """K (2, 8) of the registry's LQR at its default weights (a reference line of the figure)."""
    v = resolve(registry.get('lqr').parameters, {}, node='lqr_node')
    return lqr_gain(v['heave_weight'], v['pitch_weight'], v['travel_weight'], v['tyre_weight'],
                    v['force_weight'], p)[0]


LINEAR_PREDICTIONS = {'passive': lambda: None, 'lqr': lqr_feedback}
"""Controllers whose closed loop is a state feedback ``u = -K x`` of the linearised car,
with the function giving their K: the figure draws their prediction beside the points."""
