"""The terminal's streams (issue 21): a closed stdout or stderr, and what the replay says.

A command started with stdout or stderr closed (``halfcar run ... >&-``, ``2>&-``) does its
work as it would with that stream sent to /dev/null: the bag is written, a successful run
exits 0, and nothing meant for the closed stream lands on the other one (or in a file that
took the stream's number). Each case is a real process started by a shell, as a user's is.
"""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from halfcar_bags.reader import read_bag

CLI = [sys.executable, '-m', 'halfcar_bringup.cli.main']
RUN = ['run', '--controller', 'pid', '--road', 'bump', '--duration', '0.2', '--quiet']
CLOSE = {'stdout': '>&-', 'stderr': '2>&-', 'both': '>&- 2>&-'}


def closed(stream: str, *argv) -> subprocess.CompletedProcess:
    """`argv` run by ``sh -c 'exec halfcar ... >&-'``: the named stream closed from the start."""
    script = f'exec "$@" {CLOSE[stream]}'
    return subprocess.run(['sh', '-c', script, 'sh', *CLI, *map(str, argv)],
                          capture_output=True, text=True, timeout=120)


def assert_clean(proc: subprocess.CompletedProcess, status: int = 0) -> None:
    assert proc.returncode == status, (proc.returncode, proc.stdout, proc.stderr)
    assert 'Traceback' not in proc.stderr + proc.stdout
    assert 'error' not in proc.stderr + proc.stdout


def assert_bag(bag: Path, samples: int = 200) -> None:
    assert (bag / 'metadata.yaml').exists(), list(bag.parent.iterdir())
    data = read_bag(bag)
    assert len(data) == samples and np.isfinite(data.force).all()


@pytest.fixture(scope='module')
def recorded(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp('recorded')
    subprocess.run([*CLI, *RUN, '--out', str(out)], check=True, capture_output=True,
                   timeout=120)
    return out / 'pid_bump'


@pytest.mark.parametrize('stream', ['stdout', 'both'])
def test_run_with_stdout_closed_writes_its_bag_and_exits_0(tmp_path, stream):
    """It used to write the bag, then fail on ``None.flush()``: exit 1."""
    proc = closed(stream, *RUN, '--out', tmp_path)
    assert_clean(proc)
    assert proc.stdout == '' and proc.stderr == ''
    assert_bag(tmp_path / 'pid_bump')


def test_run_with_stderr_closed_exits_0_with_its_metrics_on_stdout(tmp_path):
    """It used to exit 1 after a successful run."""
    proc = closed('stderr', *RUN, '--out', tmp_path, '--json')
    assert_clean(proc)
    metrics = json.loads(proc.stdout)          # JSON only: the bag: line went nowhere
    assert metrics['samples'] == 200
    assert_bag(tmp_path / 'pid_bump')


def test_a_file_opened_after_a_closed_stream_does_not_take_its_place(tmp_path):
    """With fd 1 or 2 closed, the next file opened gets that number; anything later written
    to 'stdout' or 'stderr' at the level of the descriptor would land in it."""
    proc = closed('both', *RUN, '--out', tmp_path, '--force')
    assert_clean(proc)
    again = subprocess.run([*CLI, 'metrics', tmp_path / 'pid_bump', '--json'],
                           capture_output=True, text=True, timeout=120)
    assert again.returncode == 0, again.stderr
    assert json.loads(again.stdout)['samples'] == 200


@pytest.mark.parametrize('stream', ['stdout', 'stderr'])
def test_metrics_with_a_closed_stream(recorded, stream):
    proc = closed(stream, 'metrics', recorded, '--json')
    assert_clean(proc)
    if stream == 'stderr':
        assert json.loads(proc.stdout)['samples'] == 200
    else:
        assert proc.stdout == ''


@pytest.mark.parametrize('stream', ['stdout', 'stderr'])
def test_replay_with_a_closed_stream(recorded, tmp_path, stream):
    proc = closed(stream, 'replay', recorded, '--controller', 'pid', '--out', tmp_path,
                  '--quiet')
    assert_clean(proc)
    assert_bag(tmp_path / 'pid_bump_replay_pid')
    proc = closed(stream, 'replay', recorded, '--controller', 'pid', '--open-loop', '--json')
    assert_clean(proc)
    if stream == 'stderr':
        assert json.loads(proc.stdout)['identical'] is True


def test_replay_open_loop_beyond_tolerance_with_stderr_closed_still_exits_1(recorded):
    proc = closed('stderr', 'replay', recorded, '--controller', 'ipid', '--open-loop')
    assert proc.returncode == 1, (proc.stdout, proc.stderr)
    assert 'Traceback' not in proc.stdout and 'first_differing_step' in proc.stdout


@pytest.mark.parametrize('stream', ['stdout', 'stderr'])
def test_compare_with_a_closed_stream(tmp_path, stream):
    proc = closed(stream, 'compare', '--roads', 'bump', '--controllers', 'passive',
                  '--no-figures', '--out', tmp_path)
    assert_clean(proc)
    assert (tmp_path / 'metrics.md').exists() and (tmp_path / 'report.html').exists()
    assert_bag(tmp_path / 'passive_bump', samples=3000)
    if stream == 'stderr':
        assert 'wrote' in proc.stdout


# -- what an open-loop replay says of a bag with a non-finite sample ------------------------------

def nan_bag(path: Path, field: str, step: int = 40) -> Path:
    """A 0.1 s PID bump run recorded with one non-finite front value of `field` at `step`."""
    from halfcar_bags.writer import BagRecorder
    from halfcar_bringup.run.runner import Sinks, run
    from halfcar_bringup.run.spec import RunSpec
    from halfcar_plant.model import Outputs

    spec = RunSpec.from_sources('pid', 'bump', 0.1)
    d = run(spec, Sinks(keep_data=True)).data
    x = np.concatenate([d.position, d.velocity], axis=1)
    with BagRecorder(path, custom_data=spec.bag_metadata()) as rec:
        for i in range(len(d)):
            out = Outputs(float(d.heave_acc[i]), float(d.pitch_acc[i]), *(
                getattr(d, f)[i].copy() for f in ('corner_pos', 'corner_vel', 'corner_acc',
                                                  'deflection', 'deflection_rate',
                                                  'tyre_deflection', 'tyre_load')))
            force = d.force[i].copy()
            if i == step:
                (force if field == 'force' else getattr(out, field))[0] = np.nan
            rec.record(float(d.t[i]), d.road[i], d.road_rate[i], out, x[i], force)
    return path


@pytest.mark.parametrize('field, signal', [('corner_pos', 'body/corners position[front]'),
                                           ('deflection', 'suspension/deflection position[front]'),
                                           ('force', 'actuator/force effort[front]')])
def test_open_loop_replay_names_the_bags_non_finite_sample(tmp_path, capsys, field, signal):
    """A NaN the controller does not act on gave 'identical' and exit 0; one it does, a
    '+nan N beyond tolerance' that did not say the bag itself holds the NaN."""
    from halfcar_bringup.cli.main import main

    bag = nan_bag(tmp_path / field, field)
    status = main(['replay', str(bag), '--controller', 'pid', '--open-loop', '--json',
                   '--tolerance', '1e-6'])
    out, err = capsys.readouterr()
    report = json.loads(out)
    assert status == 1, err
    assert report['nonfinite_samples'] == 1 and report['first_nonfinite_step'] == 40
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f'halfcar: {bag}: pid: '), err
    assert f"the bag's sample 40 (t = 0.04 s) of {signal} is not finite" in lines[0]
    assert 'within tolerance' not in err and 'beyond tolerance' not in err

    status = main(['regress', str(tmp_path)])
    out, err = capsys.readouterr()
    assert status == 1 and 'FAIL' in out, (out, err)
    assert f"the bag's sample 40 (t = 0.04 s) of {signal}" in err


def test_open_loop_replay_of_a_finite_bag_reports_no_non_finite_sample(recorded, capsys):
    from halfcar_bringup.cli.main import main

    assert main(['replay', str(recorded), '--controller', 'pid', '--open-loop', '--json']) == 0
    report = json.loads(capsys.readouterr().out)
    assert report['nonfinite_samples'] == 0 and report['first_nonfinite_step'] is None


# -- a stream whose reader goes away while the command runs ------------------------------------

def test_run_whose_stderr_reader_went_away_still_records_its_bag(tmp_path):
    """The note about the file's other namespace met a closed pipe: BrokenPipeError ended the
    command before the run, with exit status 0 and no bag."""
    params = tmp_path / 'other.yaml'
    params.write_text('/other_ns/plant_node:\n  ros__parameters:\n    sprung_mass: 550.0\n')
    proc = subprocess.Popen([*CLI, *RUN, '--out', str(tmp_path), '--params', str(params)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    proc.stderr.close()                     # the reader is gone before the note is written
    out, _ = proc.communicate(timeout=120)
    assert proc.returncode == 0, out
    assert out.startswith('bag: ') and 'samples' in out
    assert_bag(tmp_path / 'pid_bump')
