"""Skyhook, groundhook and hybrid: the closed form of a quarter car, and the semi-active damper.

With J = M a b the half-car's corners decouple (z1'' = F_f (a + b) / (M b), no rear force
in it): the front corner is a quarter car of body mass M b / (a + b) = 250 kg.  Its
response to a road sine under u = -c_sky z1' + c_gnd zf' is the solution of two complex
linear equations, the closed form the simulation is held to.
"""

import numpy as np
import pytest

from halfcar_bringup.cli import main as cli
from halfcar_bringup.run.runner import Sinks, run
from halfcar_bringup.run.spec import RunSpec
from halfcar_controller.skyhook import semi_active_force

M, A_, B_, MT, K, C, KT = 500.0, 1.5, 1.5, 30.0, 1.0e4, 1000.0, 1.0e5
AMPLITUDE = 1.0e-3


def quarter_car_velocity(f, c_sky, c_gnd):
    """|Z1' / Z0| of the quarter car (body M b / L on k, c; wheel on kt) under the hook law."""
    s = 2j * np.pi * f
    ms = M * B_ / (A_ + B_)
    susp = K + C * s
    # body:  ms s^2 Z1 = -susp (Z1 - Zw) + U;  wheel: MT s^2 Zw = susp (Z1 - Zw) - U - KT (Zw - Z0)
    # with U = -c_sky s Z1 + c_gnd s Zw
    lhs = np.array([[ms * s**2 + susp + c_sky * s, -susp - c_gnd * s],
                    [-susp - c_sky * s, MT * s**2 + susp + KT + c_gnd * s]])
    z1, _ = np.linalg.solve(lhs, np.array([0.0, KT]))
    return abs(s * z1)


def simulated_velocity(controller, f, values):
    periods = max(2, int(np.ceil(2.0 * f)))
    duration = 4.0 + periods / f
    src = [{'road_node': {'sine_frequency': f, 'sine_amplitude': AMPLITUDE},
            'plant_node': {'pitch_inertia': M * A_ * B_},
            f'{controller}_node': values}]
    data = run(RunSpec.from_sources(controller, 'sine', duration, src),
               Sinks(keep_data=True)).data
    t = np.asarray(data.t)
    keep = t >= duration - periods / f - 1e-9
    w = 2 * np.pi * f
    basis = np.column_stack([np.sin(w * t[keep]), np.cos(w * t[keep]), np.ones(keep.sum())])
    coef = np.linalg.lstsq(basis, np.asarray(data.corner_vel)[keep, 0], rcond=None)[0]
    return np.hypot(coef[0], coef[1]) / AMPLITUDE


@pytest.mark.parametrize('controller,values,c_sky,c_gnd', [
    ('skyhook', {}, 2000.0, 0.0),
    ('groundhook', {}, 0.0, 1000.0),
    ('hybrid', {'sky_damping': 3000.0, 'ground_damping': 800.0}, 3000.0, 800.0),
])
def test_active_hooks_equal_the_quarter_car_closed_form(controller, values, c_sky, c_gnd):
    """Tolerance 2 %: the force is held over each 1 ms step, a delay of dt / 2 whose phase
    w dt / 2 is below 1 % at the highest frequency (3 Hz); the 1 mm road keeps the model
    linear to 1e-6."""
    for f in (0.5, 1.0, 3.0):
        want = quarter_car_velocity(f, c_sky, c_gnd)
        got = simulated_velocity(controller, f, values)
        assert got == pytest.approx(want, rel=0.02), (controller, f, got, want)
    # and the law matters: at the body mode skyhook is far below the passive car
    if controller == 'skyhook':
        assert quarter_car_velocity(1.0, c_sky, 0.0) < 0.6 * quarter_car_velocity(1.0, 0.0, 0.0)


def test_semi_active_force_is_the_clipped_damper():
    rng = np.random.default_rng(7)
    for demand, rate in zip(rng.normal(0, 800, 2000), rng.normal(0, 0.3, 2000)):
        u = semi_active_force(demand, rate, 200.0, 3000.0)
        assert u * rate <= 0.0
        c = -u / rate
        assert 200.0 - 1e-9 <= c <= 3000.0 + 1e-9
        if demand * rate < 0 and 200.0 <= -demand / rate <= 3000.0:
            assert u == pytest.approx(demand, rel=1e-12)   # inside the range: the demand itself
    assert semi_active_force(500.0, 0.0, 200.0, 3000.0) == 0.0


@pytest.mark.parametrize('controller', ['skyhook', 'groundhook', 'hybrid'])
def test_semi_active_runs_only_dissipate_within_the_damping_range(controller):
    c_min, c_max, limit = 200.0, 2500.0, 2500.0
    for road in ('bump', 'random'):
        def forces(semi):
            src = [{f'{controller}_node': {'semi_active': semi, 'damping_min': c_min,
                                           'damping_max': c_max}}]
            data = run(RunSpec.from_sources(controller, road, 3.0, src),
                       Sinks(keep_data=True)).data
            return np.asarray(data.force), np.asarray(data.deflection_rate)

        u, rate = forces(True)
        power = u * rate
        assert power.max() <= 0.0, (controller, road, power.max())
        moving = np.abs(rate) > 1e-6
        c = -u[moving] / rate[moving]
        assert c.max() <= c_max * (1 + 1e-9)
        assert np.all((c >= c_min * (1 - 1e-9)) | (np.abs(u[moving]) >= limit))
        # the law uses its range: both ends and the inside are reached
        assert np.isclose(c, c_min).any() and np.isclose(c, c_max).any()
        assert ((c > c_min * 1.01) & (c < c_max * 0.99)).any()
        # the active law does push (so the check above is not vacuous)
        u_act, rate_act = forces(False)
        assert (u_act * rate_act).max() > 0.0


def test_a_damper_range_upside_down_is_one_line(tmp_path, capsys):
    status = cli.main(['run', '--controller', 'hybrid', '--road', 'bump', '--duration', '0.01',
                       '--quiet', '--out', str(tmp_path), '--set', 'hybrid_node.semi_active=true',
                       '--set', 'hybrid_node.damping_min=4000'])
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2 and len(err) == 1
    assert 'hybrid_node.damping_min = 4000' in err[0] and 'damping_max = 3000' in err[0]
