"""The hostile-user pass of issue 11 on the command line: one line per error, the right status.

Most cases call the CLI entry point in process (fast); signals and imports
need a real process.
"""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from halfcar_bringup.cli import main as cli
from halfcar_bringup.run.outcome import usable_jobs

CLI = [sys.executable, '-m', 'halfcar_bringup.cli.main']
RUN = ['run', '--controller', 'pid', '--road', 'bump', '--duration', '0.05', '--quiet']


def halfcar(capsys, *argv):
    """(status, stdout, stderr) of one in-process call."""
    status = cli.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    assert 'Traceback' not in err and 'internal error' not in err, err
    return status, out, err


def one_error(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith('halfcar: error: '), err
    return lines[0]


def strict_json(text: str):
    def refuse(name):
        raise ValueError(f'{name} is not JSON')
    return json.loads(text, parse_constant=refuse)


# -- --params files ------------------------------------------------------------------------------

def write(tmp_path, text, name='p.yaml') -> Path:
    path = tmp_path / name
    path.write_bytes(text.encode() if isinstance(text, str) else text)
    return path


def test_billion_laughs_is_refused_at_once(tmp_path, capsys):
    lines = ['a: &a ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]']
    for i in range(1, 10):
        prev, name = chr(96 + i), chr(97 + i)
        lines.append(f'{name}: &{name} [' + ', '.join([f'*{prev}'] * 9) + ']')
    lines.append('plant_node: {ros__parameters: {sprung_mass: *j}}')
    path = write(tmp_path, '\n'.join(lines))
    t0 = time.monotonic()
    status, _, err = halfcar(capsys, *RUN, '--out', tmp_path / 'o', '--params', path)
    assert time.monotonic() - t0 < 2.0
    assert status == 2 and 'aliases are expanded' in one_error(err)


@pytest.mark.parametrize('text, needle', [
    ('[' * 5000 + ']' * 5000, 'nest'),
    ('plant_node:\n' + ''.join(' ' * (i + 1) + f'k{i}:\n' for i in range(300)), 'deeper than 32'),
    (b'\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR\xff\xfe', 'not a text file'),
    ('plant_node: {ros__parameters: {sprung_mass: !!float abc}}', 'plant_node.sprung_mass'),
    ('plant_node: {ros__parameters: {sprung_mass: ' + '9' * 309 + '}}', '(309 characters)'),
    ('plant_node: {ros__parameters: {sprung_mass: !!python/object:os.system x}}',
     'plant_node.sprung_mass'),
    ('plant_node: {ros__parameters: {a: 1.4, a: 1.6}}', "'a' appears twice"),
    ('plant_node: {ros__parameters: {a: 1.4}}\n/halfcar/plant_node: {ros__parameters: {a: 1.6}}',
     "given by both 'plant_node' and '/halfcar/plant_node'"),
    ('- 1\n- 2', 'expected a mapping'),
    ('plant_node: 3', 'ros__parameters mapping'),
    ('plant_node: {foo: 1}', "'plant_node/foo' must hold a ros__parameters mapping"),
    ('plant_node: {ros__parameters: {a: 1.4}, extra: 2}', "'extra' beside ros__parameters"),
])
def test_bad_parameter_files_are_one_line_naming_the_file(tmp_path, capsys, text, needle):
    path = write(tmp_path, text)
    status, _, err = halfcar(capsys, *RUN, '--out', tmp_path / 'o', '--params', path)
    line = one_error(err)
    assert status == 2 and needle in line
    assert str(path) in line or 'is not allowed' in line  # ranges are checked after merging
    assert len(line) < 500
    assert '9' * 100 not in line
    assert not (tmp_path / 'o').exists()


def test_params_namespaces_follow_rcl(tmp_path, capsys):
    path = write(tmp_path, '/other_ns/plant_node: {ros__parameters: {sprung_mass: 3000.0}}\n'
                           '/halfcar/plant_node: {ros__parameters: {pitch_inertia: 1000.0}}\n'
                           '/**/road_node: {ros__parameters: {speed: 10.0}}\n'
                           'plant_node: {ros__parameters: {pitch_inertia: 1000.0, a: 1.4}}\n'
                           'halfcar: {pid_node: {ros__parameters: {kp: 2500.0}}}\n'
                           'other_ns: {pid_node: {ros__parameters: {kp: 1.0}}}\n')
    status, out, err = halfcar(capsys, *RUN, '--out', tmp_path / 'o', '--params', path, '--json')
    assert status == 0, err
    assert "'/other_ns/plant_node' is not in namespace /halfcar: not applied" in err
    from halfcar_bags.reader import read_metadata

    meta = read_metadata(tmp_path / 'o' / 'pid_bump')
    plant = json.loads(meta['halfcar.plant_parameters'])
    assert plant['sprung_mass'] == 500.0 and plant['pitch_inertia'] == 1000.0 and plant['a'] == 1.4
    assert json.loads(meta['halfcar.controller_parameters'])['kp'] == 2500.0
    assert "'/other_ns/pid_node' is not in namespace /halfcar" in err
    assert json.loads(meta['halfcar.road_parameters'])['speed'] == 10.0
    strict_json(out)


def test_set_accepts_the_fully_qualified_node_name_as_files_do(tmp_path, capsys):
    status, out, err = halfcar(capsys, *RUN, '--out', tmp_path, '--json',
                               '--set', '/halfcar/plant_node.sprung_mass=550')
    assert status == 0, err
    status, _, err = halfcar(capsys, *RUN, '--out', tmp_path / 'x',
                             '--set', '/elsewhere/plant_node.sprung_mass=550')
    assert status == 2 and 'not in namespace /halfcar' in one_error(err)


@pytest.mark.parametrize('value', ['[1', "'", '@x', '*a', '!!python/object:os.system x', '{a',
                                   '!!float abc', '1' * 5000, '&a [*a]'])
def test_non_yaml_set_values_are_one_line(tmp_path, capsys, value):
    status, _, err = halfcar(capsys, *RUN, '--out', tmp_path, '--set', f'plant_node.a={value}')
    line = one_error(err)
    assert status == 2 and '--set plant_node.a=' in line and len(line) < 500


# -- --out, --duration, exit statuses -------------------------------------------------------------

@pytest.mark.parametrize('target', ['file', '/dev/null', '/proc/halfcar', 'under_file'])
def test_out_where_no_bag_can_be_written_is_one_line(tmp_path, capsys, target):
    (tmp_path / 'file').write_text('x')
    out = {'file': tmp_path / 'file', 'under_file': tmp_path / 'file' / 'sub'}.get(target, target)
    status, _, err = halfcar(capsys, *RUN, '--out', out)
    assert status == 2 and f'--out {out}: cannot write a bag there' in one_error(err)
    assert (tmp_path / 'file').read_text() == 'x'


@pytest.mark.skipif(os.geteuid() == 0, reason='root writes into a read-only directory')
def test_out_in_a_read_only_directory_is_one_line(tmp_path, capsys):
    ro = tmp_path / 'ro'
    ro.mkdir(mode=0o555)
    status, _, err = halfcar(capsys, *RUN, '--out', ro / 'bags')
    assert status == 2 and 'cannot write a bag there' in one_error(err)


def test_a_duration_under_half_a_step_is_refused_before_any_io(tmp_path, capsys):
    status, _, err = halfcar(capsys, *RUN[:-3], '--duration', '0.0004', '--out', tmp_path / 'o')
    assert status == 2 and 'less than half a step' in one_error(err)
    assert not (tmp_path / 'o').exists()


def test_json_is_valid_json_only_with_null_for_non_finite(tmp_path, capsys):
    status, out, err = halfcar(capsys, *RUN[:-3], '--duration', '0.01', '--out', tmp_path,
                               '--json')
    assert status == 0, err
    metrics = strict_json(out)
    assert metrics['heave_acc_fft_peak_hz'] is None  # too short for a spectrum: NaN inside
    assert f'bag: {tmp_path}' in err
    status, again, _ = halfcar(capsys, 'metrics', tmp_path / 'pid_bump', '--json')
    assert status == 0 and strict_json(again) == metrics


def test_force_limit_zero_runs_and_replays_without_dividing_by_zero(tmp_path, capsys):
    status, out, err = halfcar(capsys, *RUN, '--out', tmp_path, '--json',
                               '--set', 'plant_node.force_limit=0')
    assert status == 0, err
    metrics = strict_json(out)
    assert metrics['force_ratio'] is None and metrics['force_saturated_share'] == 1.0
    bag = tmp_path / 'pid_bump'
    status, _, err = halfcar(capsys, 'replay', bag, '--controller', 'pid', '--out', tmp_path)
    assert status == 0, err
    status, out, err = halfcar(capsys, 'replay', bag, '--controller', 'pid', '--open-loop')
    assert status == 0 and 'identical                         True' in out, out


def make_bag(path: Path, road_at) -> Path:
    from halfcar_bags.writer import BagRecorder
    from halfcar_plant.model import VehicleParams
    from halfcar_plant.plant import Plant

    plant = Plant(VehicleParams())
    with BagRecorder(path) as rec:
        for k in range(200):
            z = road_at(k)
            rec.record(k * 1e-3, z, np.zeros(2), plant.outputs(z), plant.x, np.zeros(2))
    return path


def test_replay_validates_overrides_as_run_does(tmp_path, capsys):
    bag = make_bag(tmp_path / 'flat', lambda k: np.zeros(2))
    for item, needle in (('foo_node.x=1', 'foo_node is not a node'),
                         ('plant_node.sprung_mass=-5', 'plant_node.sprung_mass = -5'),
                         ('pid_node.kd=1e9', 'pid_node.kd'),
                         ('plant_node.suspension_damping=1e6', 'RK4 bound')):
        for mode in ([], ['--open-loop']):
            status, _, err = halfcar(capsys, 'replay', bag, '--controller', 'pid', '--out',
                                     tmp_path / 'r', '--set', item, *mode)
            assert status == 2 and needle in one_error(err), (item, mode, err)
    assert not (tmp_path / 'r').exists()


def test_a_run_that_goes_non_finite_exits_1_with_one_line_and_keeps_its_bag(tmp_path, capsys):
    bag = make_bag(tmp_path / 'huge', lambda k: np.array([1e300 if k > 50 else 0.0, 0.0]))
    status, out, err = halfcar(capsys, 'replay', bag, '--controller', 'passive',
                               '--out', tmp_path, '--json')
    assert status == 1, err
    line = [x for x in err.splitlines() if x.startswith('halfcar: error:')]
    assert len(line) == 1 and 'non-finite' in line[0] and 'keeps the samples' in line[0]
    assert out == ''
    assert (tmp_path / 'huge_replay_passive' / 'metadata.yaml').exists()


def test_metrics_of_a_bag_with_nan_samples_is_not_silent(tmp_path, capsys):
    from halfcar_bags.writer import BagRecorder
    from halfcar_plant.model import VehicleParams
    from halfcar_plant.plant import Plant

    plant = Plant(VehicleParams())
    with BagRecorder(tmp_path / 'nan') as rec:
        for k in range(100):
            out = plant.outputs(np.zeros(2))
            if k == 40:
                out = out._replace(heave_acc=float('nan'))
            rec.record(k * 1e-3, np.zeros(2), np.zeros(2), out, plant.x, np.zeros(2))
    status, out, err = halfcar(capsys, 'metrics', tmp_path / 'nan', '--json')
    assert status == 1 and 'non-finite samples' in one_error(err)
    assert strict_json(out)['heave_acc_rms_mps2'] is None


def test_python_warnings_are_one_line(tmp_path, capsys):
    bag = make_bag(tmp_path / 'cut', lambda k: np.zeros(2))
    mcap = next(bag.glob('*.mcap'))
    mcap.write_bytes(mcap.read_bytes()[:mcap.stat().st_size * 6 // 10])   # cut short: warns
    status, out, err = halfcar(capsys, 'metrics', bag)
    warn = [x for x in err.splitlines() if 'warning' in x]
    assert warn and all(x.startswith('halfcar: warning: ') for x in warn), err
    assert len(err.strip().splitlines()) == len(warn)


# -- compare ------------------------------------------------------------------------------------

@pytest.mark.parametrize('jobs', ['0', '-3', '100000'])
def test_compare_jobs_outside_the_cores_is_refused_with_the_range(tmp_path, capsys, jobs):
    status, _, err = halfcar(capsys, 'compare', '--jobs', jobs, '--out', tmp_path / 'o')
    cores = usable_jobs()
    assert status == 2 and f'expected an integer in [1, {cores}]' in one_error(err)
    assert not (tmp_path / 'o').exists()


@pytest.mark.parametrize('flag, names', [('--controllers', ['pid', 'pid']),
                                         ('--roads', ['bump', 'sine', 'bump'])])
def test_compare_refuses_duplicate_names(tmp_path, capsys, flag, names):
    status, _, err = halfcar(capsys, 'compare', flag, *names, '--out', tmp_path / 'o')
    assert status == 2 and 'twice' in one_error(err)


# -- signals ------------------------------------------------------------------------------------

def wait_for_bag(bag: Path, proc, timeout=60.0):
    """Until the run is writing `bag` (in its temporary directory beside the target)."""
    deadline = time.monotonic() + timeout

    def writing():
        return list(bag.parent.glob(f'.{bag.name}.partial-*/*.mcap')) or list(bag.glob('*.mcap'))

    while not writing() and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.02)
    time.sleep(0.2)


def test_sigterm_exits_143_with_a_finalised_bag(tmp_path):
    proc = subprocess.Popen(CLI + ['run', '--controller', 'passive', '--road', 'random',
                                   '--duration', '3600', '--out', str(tmp_path)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    bag = tmp_path / 'passive_random'
    wait_for_bag(bag, proc)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143, err
    assert 'interrupted' in err and 'Traceback' not in err
    assert (bag / 'metadata.yaml').exists()


def test_sigint_of_replay_says_interrupted_and_exits_130(tmp_path):
    assert subprocess.run(CLI + ['run', '--controller', 'passive', '--road', 'sine', '--duration',
                                 '300', '--out', str(tmp_path), '--quiet'],
                          capture_output=True).returncode == 0
    long_bag = tmp_path / 'passive_sine'
    proc = subprocess.Popen(CLI + ['replay', str(long_bag), '--controller', 'mfaflc', '--out',
                                   str(tmp_path / 'r')],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    wait_for_bag(tmp_path / 'r' / 'passive_sine_replay_mfaflc', proc)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert 'interrupted' in err and 'Traceback' not in err


def test_ctrl_c_during_imports_gives_no_traceback():
    """SIGINT at several moments after the interpreter is up (its own start is not ours)."""
    start = ('import sys, runpy; sys.stderr.write("up\\n"); sys.stderr.flush(); '
             'sys.argv = ["halfcar", "metrics", "/nonexistent"]; '
             'runpy.run_module("halfcar_bringup.cli.main", run_name="__main__")')
    subprocess.run([sys.executable, '-c', 'import halfcar_bringup.cli.main'], check=True)  # .pyc
    for delay in (0.02, 0.05, 0.08, 0.1, 0.15, 0.2, 0.3, 0.4):
        proc = subprocess.Popen([sys.executable, '-c', start], stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True,
                                preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
        assert proc.stderr.readline() == 'up\n'
        time.sleep(delay)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
        assert 'Traceback' not in err, (delay, err)
        assert proc.returncode in (130, 2, -signal.SIGINT), (delay, proc.returncode, err)


def compare_proc(tmp_path, *extra):
    return subprocess.Popen(CLI + ['compare', '--roads', 'random', '--controllers', 'passive',
                                   'pid', 'ipid', '--out', str(tmp_path), '--no-figures',
                                   '--set', 'plant_node.duration=3600', *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def children(pid: int) -> list[int]:
    out = subprocess.run(['ps', '-o', 'pid=', '--ppid', str(pid)], capture_output=True,
                         text=True).stdout
    return [int(x) for x in out.split()]


@pytest.mark.parametrize('sig, status', [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_a_signal_ends_compare_cleanly_claiming_nothing(tmp_path, sig, status):
    proc = compare_proc(tmp_path, '--jobs', str(min(2, usable_jobs())))
    wait_for_bag(tmp_path / 'passive_random', proc)
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == status, err
    assert 'interrupted' in err and 'Traceback' not in err and 'wrote' not in out
    assert not (tmp_path / 'metrics.md').exists()
    assert (tmp_path / 'passive_random' / 'metadata.yaml').exists()


@pytest.mark.skipif(not sys.platform.startswith('linux') or os.cpu_count() < 2,
                    reason='PR_SET_PDEATHSIG is Linux; two workers need two cores')
def test_compare_runs_on_threads_so_a_kill_leaves_no_process_behind(tmp_path):
    """compare's runs are threads of its own process (`run.executors.LocalExecutor`; until
    issue 16 they were forked workers that had to die with their parent): while two run at
    once it has no child process, so killing it leaves none."""
    proc = compare_proc(tmp_path, '--jobs', '2')
    wait_for_bag(tmp_path / 'passive_random', proc)
    assert children(proc.pid) == []
    proc.kill()
    proc.wait(timeout=30)


def test_the_parameter_files_namespace_is_the_graphs():
    from halfcar_bringup.run import param_files as config
    from halfcar_bringup.run import ros_params as run_config

    assert config.NAMESPACE == run_config.DEFAULT_NAMESPACE
    assert config.node_of('/halfcar/plant_node') == 'plant_node'
    assert config.node_of('/**/plant_node') == 'plant_node'
    assert config.node_of('/halfcar/*') == '/**'
    assert config.node_of('/*/plant_node') == 'plant_node'
    assert config.node_of('/plant_node') is None          # the root namespace
    assert config.node_of('/halfcar/sub/plant_node') is None
    assert config.node_of('/other/**') is None


@pytest.mark.parametrize('text', ['[1', "'", '@x', '*a', '&a [1, *a]', '!!float abc',
                                  '!!python/object:os.system x', '1' * 5000])
def test_parse_value_for_grid_values_is_one_parameter_error(text):
    """The value parser ``halfcar sweep --grid`` uses: one ParameterError line, bounded."""
    from halfcar_plant.parameters import ParameterError, parse_value

    with pytest.raises(ParameterError) as err:
        parse_value(text, '--grid plant_node.a')
    line = str(err.value)
    assert '\n' not in line and line.startswith('--grid plant_node.a') and len(line) < 300


def test_shown_is_bounded_for_huge_and_shared_values():
    from halfcar_plant.parameters import shown

    laughs = ['lol'] * 9
    for _ in range(9):
        laughs = [laughs] * 9
    t0 = time.monotonic()
    assert len(shown(laughs)) < 80 and len(shown(10 ** 5000)) < 80
    assert len(shown('9' * 309)) < 80 and '(311 characters)' in shown('9' * 309)
    assert time.monotonic() - t0 < 0.5
