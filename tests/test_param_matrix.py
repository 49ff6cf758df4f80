"""Every parameter against hostile values, and every range's ends on every controller and road.

The first matrix goes through the CLI entry point in process: each case ends
with an exit status and, when refused, one line naming the parameter; never a
traceback.  The second runs the ends of every range (the validation path of
``halfcar run``, then the embedded graph in memory) and finds no run that is
accepted and then goes non-finite.
"""

from pathlib import Path

import numpy as np
import pytest

from halfcar_bringup.cli import main as cli
from halfcar_bringup.run import runner
from halfcar_bringup.run.spec import RunSpec
from halfcar_controller import registry
from halfcar_controller.base import CONTROLLER_NODE_PARAMETERS
from halfcar_plant.parameters import PLANT_NODE_PARAMETERS, PLANT_PARAMETERS, ParameterError
from road_profile.parameters import ROAD_NODE_PARAMETERS, ROAD_PARAMETERS

HOSTILE = ['nan', 'inf', '-inf', '1e308', '-0', '', 'abc', '[1, 2]', '[1']
"""nan, infinities, the largest double, negative zero, empty, a string, a list, bad YAML."""

SHARED = ([('plant_node', s) for s in PLANT_PARAMETERS + PLANT_NODE_PARAMETERS]
          + [('road_node', s) for s in ROAD_PARAMETERS + ROAD_NODE_PARAMETERS])


def every_parameter():
    """(controller, node, spec): the shared nodes with pid, each controller's own with it."""
    for node, spec in SHARED:
        yield 'pid', node, spec
    for name, entry in registry.CONTROLLERS.items():
        for spec in entry.parameters + CONTROLLER_NODE_PARAMETERS:
            yield name, entry.node_name, spec


def test_hostile_values_of_every_parameter_give_an_exit_status_and_one_line(tmp_path, capsys):
    cases = [(c, n, s, v) for c, n, s in every_parameter() for v in HOSTILE]
    assert len(cases) > 500
    problems = []
    for i, (controller, node, spec, value) in enumerate(cases):
        argv = ['run', '--controller', controller, '--road', 'bump', '--duration', '0.01',
                '--quiet', '--out', str(tmp_path / str(i)), '--set', f'{node}.{spec.name}={value}']
        status = cli.main(argv)
        out, err = capsys.readouterr()
        case = f'{node}.{spec.name}={value!r}'
        errors = [line for line in err.splitlines() if line.startswith('halfcar: error:')]
        if 'Traceback' in err or 'internal error' in err or status not in (0, 1, 2):
            problems.append(f'{case}: status {status}: {err[-300:]}')
        elif status == 2:
            if len(err.strip().splitlines()) != 1 or len(errors) != 1:
                problems.append(f'{case}: refused without exactly one line: {err!r}')
            elif f'{node}.{spec.name}' not in errors[0] and '--set' not in errors[0]:
                problems.append(f'{case}: the line names neither the parameter nor --set: '
                                f'{errors[0]}')
        elif status == 1:
            if len(errors) != 1 or 'non-finite' not in errors[0]:
                problems.append(f'{case}: failed without the non-finite line: {err!r}')
        elif 'heave_acc_rms_mps2' not in out:
            problems.append(f'{case}: accepted but printed no metrics')
    assert not problems, f'{len(problems)} of {len(cases)} cases:\n' + '\n'.join(problems[:20])


def range_ends():
    """(controller, road, node, name, value) for each end of each numeric range."""
    for controller, entry in registry.CONTROLLERS.items():
        own = [(entry.node_name, s) for s in entry.parameters + CONTROLLER_NODE_PARAMETERS]
        for road in ('bump', 'sine', 'random'):
            for node, spec in SHARED + own:
                for v in (spec.low, spec.high):
                    if v is not None and spec.kind in ('double', 'double_pair', 'integer'):
                        yield controller, road, node, spec.name, (
                            int(v) if spec.kind == 'integer' else float(v))


def test_the_ends_of_every_range_are_refused_up_front_or_stay_finite():
    cases = list(range_ends())
    assert len(cases) > 700
    refused, ran, silent = [], 0, []
    for controller, road, node, name, value in cases:
        try:
            spec = RunSpec.from_sources(controller, road, 0.03, [{node: {name: value}}])
        except ParameterError as err:
            line = str(err)
            assert '\n' not in line and name in line, line
            refused.append(f'{node}.{name}={value}')
            continue
        run = runner.run(spec, runner.Sinks(keep_data=True)).data
        ran += 1
        signals = (run.position, run.velocity, run.heave_acc, run.pitch_acc, run.force,
                   run.tyre_load, run.deflection)
        if not all(np.isfinite(s).all() for s in signals):
            silent.append(f'{controller} {road} {node}.{name}={value}')
    assert not silent, f'{len(silent)} accepted runs went non-finite: {silent[:10]}'
    assert ran > 0.9 * len(cases)
    # the ones refused are the stiff damper, and the road's rate and duration differing from
    # the plant's
    assert set(refused) == {'plant_node.suspension_damping=1000000.0', 'road_node.rate_hz=100',
                            'road_node.rate_hz=20000', 'road_node.duration=0.0',
                            'road_node.duration=86400.0'}


@pytest.mark.parametrize('sets, names', [
    (['plant_node.suspension_damping=1e6'], ['suspension_damping', 'rate_hz']),
    (['plant_node.tyre_stiffness=1e8', 'plant_node.unsprung_mass=1'],
     ['tyre_stiffness', 'unsprung_mass', 'rate_hz']),
    (['plant_node.rate_hz=100', 'plant_node.tyre_stiffness=1e7'],
     ['tyre_stiffness', 'rate_hz = 100']),
])
def test_what_rk4_cannot_integrate_is_refused_naming_the_parameters_and_the_bound(
        tmp_path, capsys, sets, names):
    argv = ['run', '--controller', 'mfaflc', '--road', 'sine', '--out', str(tmp_path)]
    for s in sets:
        argv += ['--set', s]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    for n in names:
        assert n in err
    assert 'RK4 bound' in err and 'expected rate_hz >=' in err
    assert not any(tmp_path.iterdir())


def test_rk4_stability_radius_matches_the_known_values():
    import math

    from halfcar_plant.stability import rk4_stability_radius

    assert rk4_stability_radius(math.pi) == pytest.approx(2.785293563, abs=1e-8)
    assert rk4_stability_radius(math.pi / 2) == pytest.approx(2 * math.sqrt(2), abs=1e-8)


def test_a_mode_just_inside_the_bound_integrates_and_one_beyond_it_does_not():
    """The bound is not a guess: RK4 on the car at 0.99 of it decays, at 1.5 x the
    unmargined radius it grows."""
    from halfcar_plant.model import VehicleParams
    from halfcar_plant.plant import Plant
    from halfcar_plant.stability import check_integrable

    stiff = {'unsprung_mass': 1.0, 'tyre_stiffness': 1e8, 'suspension_damping': 0.0}
    with pytest.raises(ParameterError):
        check_integrable({**stiff, 'rate_hz': 3000})
    check_integrable({**stiff, 'rate_hz': 4000})
    for rate, grows in ((4000, False), (2500, True)):
        p = Plant(VehicleParams(kt=(1e8, 1e8), mt=(1.0, 1.0), c=(0.0, 0.0)), dt=1.0 / rate)
        p.x[2] = 1e-3
        with np.errstate(all='ignore'):
            for _ in range(2000):
                p.step(np.zeros(2), np.zeros(2))
        assert (not np.isfinite(p.x).all() or np.abs(p.x).max() > 1.0) == grows


REFERENCE_BAG = Path(__file__).resolve().parents[1] / 'bags' / 'reference' / 'pid_sine'


@pytest.mark.parametrize('command', ['replay', 'compare'])
def test_replay_and_compare_refuse_what_run_refuses(tmp_path, capsys, command):
    problems = []
    for i, (controller, node, spec) in enumerate(every_parameter()):
        item = f'{node}.{spec.name}=nan'
        if command == 'replay':
            argv = ['replay', str(REFERENCE_BAG), '--controller', controller, '--open-loop']
        else:
            argv = ['compare', '--controllers', controller, '--out', str(tmp_path / str(i))]
        status = cli.main([*argv, '--set', item])
        _, err = capsys.readouterr()
        lines = err.strip().splitlines()
        if status != 2 or len(lines) != 1 or f'{node}.{spec.name}' not in lines[0]:
            problems.append(f'{command} --set {item}: status {status}: {err!r}')
    assert not problems, '\n'.join(problems[:20])
