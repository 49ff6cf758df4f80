"""Preview MPC: its constraints, its preview of the rear road, its estimator, determinism.

Runs go through the graph's Python path (OSQP per solve): short, 0.6-1 s of the bump.
"""

import sys

import numpy as np
import pytest

pytest.importorskip('osqp')
pytest.importorskip('scipy')

from halfcar_bringup.run.graph import run_graph  # noqa: E402
from halfcar_bringup.run.spec import RunSpec  # noqa: E402
from halfcar_controller import registry  # noqa: E402
from halfcar_controller.preview import FrontRoadPreview  # noqa: E402
from halfcar_plant.parameters import ParameterError  # noqa: E402
from halfcar_plant.rundata import Measurement, RunBuffer  # noqa: E402


class Watch:
    """The controller, with what each solve predicted and the road it estimated."""

    def __init__(self, core):
        self.core = core
        self.excess, self.active, self.road = [], [], []

    def update(self, t, meas, dt):
        solves = getattr(self.core, 'solves', 0)
        u = self.core.update(t, meas, dt)
        if self.core.solves > solves:
            self.excess.append(float(np.max(self.core.prediction - self.core.allowed)))
            self.active.append(float(np.max(self.core.prediction)))
        self.road.append(self.core.estimator.xi[8:10].copy())
        return u


def _run(duration=1.0, road='bump', **params):
    spec = RunSpec.from_sources('mpc', road, duration, [{'mpc_node': params}])
    road_obj, plant, core = spec.build()
    watch = Watch(core)
    buf = RunBuffer()
    run_graph(road_obj, plant, watch, spec.duration, sinks=[buf])
    return buf.data(), watch


def test_force_never_beyond_its_limit_and_reaches_it():
    data, _ = _run(0.6, force_limit=300.0)
    peak = np.abs(data.force).max()
    assert peak <= 300.0
    assert peak >= 299.0            # the bump asks for more: the limit is what held it


def test_soft_constraints_hold_on_the_prediction_with_their_slack():
    data, watch = _run(0.6, travel_limit=0.03, tyre_load_ratio=0.5)
    # every solve keeps |y| / limit <= 1 + slack on its linear prediction, within OSQP's
    # tolerance (1e-3 of the scaled rows, 60 iterations at most)
    assert max(watch.excess) <= 0.02
    # and the constraints were active: the prediction reached its limit
    assert max(watch.active) >= 0.98


def test_the_rear_corner_uses_the_road_the_front_revealed():
    on, _ = _run(0.8, preview=True)
    off, _ = _run(0.8, preview=False)
    rear = slice(None), 1
    # the rear wheel meets the bump 0.2 s after the front (3 m at 15 m/s): with preview its
    # body corner moves less and its tyre load swings less
    assert np.abs(on.corner_acc[rear]).max() < 0.8 * np.abs(off.corner_acc[rear]).max()
    assert np.abs(on.tyre_load[rear]).max() < 0.85 * np.abs(off.tyre_load[rear]).max()


def test_the_front_measurements_reveal_the_road():
    data, watch = _run(0.6)
    est = np.array(watch.road)[:, 0]
    true = np.asarray(data.road)[:, 0]
    # on the 5 cm bump the front road estimate stays within 10 % of the bump height
    assert np.abs(est - true).max() < 0.1 * 0.05
    assert np.abs(est).max() > 0.045


def test_front_road_preview_delays_by_the_wheelbase_over_the_speed():
    dt, speed, wheelbase = 1e-3, 15.0, 3.0          # lag = 200 steps exactly
    p = FrontRoadPreview(dt, speed, wheelbase)
    for k in range(300):
        p.push(float(k))
    # newest sample k = 299: the rear now is where the front was 200 steps ago, and
    # 50 steps ahead where it was 150 steps ago; beyond the lag the newest is held
    np.testing.assert_allclose(p.rear(np.array([0, 50, 200, 250])), [99.0, 149.0, 299.0, 299.0])
    half = FrontRoadPreview(dt, speed, 2.9925)      # lag = 199.5 steps: interpolated
    for k in range(300):
        half.push(float(k))
    np.testing.assert_allclose(half.rear(np.array([0])), [99.5])
    fresh = FrontRoadPreview(dt, speed, wheelbase)
    fresh.push(1.0)
    assert fresh.rear(np.array([0]))[0] == 0.0      # before the start the road was flat


def test_same_inputs_same_forces():
    a, _ = _run(0.3)
    b, _ = _run(0.3)
    assert np.array_equal(a.force, b.force)


def test_bad_values_are_one_line_naming_the_parameter():
    with pytest.raises(ValueError, match=r'mpc_node\.horizon'):
        registry.get('mpc').create({'horizon': 1})
    with pytest.raises(ValueError, match='one vehicle'):
        z = np.zeros((2, 3))
        registry.get('mpc').create().update(0.0, Measurement(z, z, z, z, z), 1e-3)


def test_a_missing_solver_is_one_line_naming_the_node(monkeypatch):
    monkeypatch.setitem(sys.modules, 'osqp', None)
    with pytest.raises(ParameterError, match='mpc_node needs osqp') as err:
        registry.get('mpc').create()
    assert '\n' not in str(err.value)
