"""``halfcar sweep``: grids, validation, rows equal to single runs, resume, a real Dask cluster."""

import contextlib
import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from halfcar_bringup.studies import sweep
from halfcar_bringup.cli.main import main

CLI = [sys.executable, '-m', 'halfcar_bringup.cli.main']
METRICS_FLOAT_TOL = 1e-12


def halfcar(*args, **kw):
    return subprocess.run(CLI + [str(a) for a in args], capture_output=True, text=True,
                          timeout=600, **kw)


def rows_of(path: Path) -> list[dict[str, str]]:
    with path.open(newline='') as f:
        return list(csv.DictReader(f))


def test_grid_values_split_at_top_level_commas_only():
    grid = sweep.parse_grid(['plant_node.unsprung_mass=[27, 30],33', 'road_node.speed=5,10'])
    assert grid == {'plant_node.unsprung_mass': ([27, 30], 33), 'road_node.speed': (5, 10)}


@pytest.mark.parametrize('item, needle', [
    ('sprung_mass=1,2', 'NODE.PARAM=V1,V2'),
    ('plant_node.sprung_mass=', 'one or more'),
])
def test_bad_grid_items_are_named(item, needle):
    with pytest.raises(sweep.SweepError, match=needle):
        sweep.parse_grid([item])


def test_seeds_are_an_inclusive_range():
    assert sweep.parse_seeds('3:5') == range(3, 6)
    assert sweep.parse_seeds('7') == range(7, 8)
    for bad in ('5:3', 'a:b', '-1:2'):
        with pytest.raises(sweep.SweepError, match='--seeds'):
            sweep.parse_seeds(bad)


def test_points_are_the_product_of_grid_seeds_and_controllers():
    study = sweep.Study(('pid', 'mfaflc'), 'random',
                        {'plant_node.sprung_mass': (450.0, 550.0), 'road_node.speed': (5.0, 10.0)},
                        (1, 2, 3))
    points = list(study.points())
    assert len(points) == len(study) == 2 * 2 * 2 * 3
    assert len({p.key() for p in points}) == len(points)
    assert points[0].sources() == [{'road_node': {'seed': 1, 'speed': 5.0},
                                    'plant_node': {'sprung_mass': 450.0}}]
    assert [p.controller for p in points[::12]] == ['pid', 'mfaflc']
    assert [p.seed for p in points[:4]] == [1, 2, 3, 1]


@pytest.mark.parametrize('grid, needle', [
    (['plant_node.sprung_mass=500,50'], 'plant_node.sprung_mass = 50'),
    (['plant_node.spring=1'], 'plant_node.spring is not a parameter'),
    (['road_node.seed=1,2'], '--seeds'),
    (['pid_node.kp=-1'], 'pid_node.kp = -1'),
])
def test_a_bad_point_stops_the_study_before_anything_runs(tmp_path, capsys, grid, needle):
    args = ['sweep', '--controllers', 'pid', '--road', 'bump', '--seeds', '1:2', '--duration',
            '0.1', '--out', str(tmp_path / 'study')]
    for g in grid:
        args += ['--grid', g]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert needle in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / 'study' / 'results.csv').exists()


def test_workers_beyond_the_cores_are_refused(tmp_path, capsys):
    n = (os.cpu_count() or 1) + 1
    assert main(['sweep', '--controllers', 'pid', '--road', 'bump', '--out', str(tmp_path),
                 '--workers', str(n)]) == 2
    assert f'expected 1 to {n - 1}' in capsys.readouterr().err


def test_a_limit_breaking_run_is_a_row_with_its_status():
    metrics = {'deflection_ratio_front': 1.2, 'tyre_load_ratio_rear': 1.01,
               'deflection_ratio_rear': 0.5, 'tyre_load_ratio_front': 0.9,
               'settling_time_s': float('nan')}
    assert sweep.status_of(metrics) == 'limit: deflection_front tyre_lift_rear'
    assert sweep.status_of({**metrics, 'heave_acc_rms_mps2': float('nan')}).startswith(
        'nonfinite')
    assert sweep.status_of({'settling_time_s': float('nan')}) == 'ok'
    assert sweep.status_of({}, 'state zc at t = 0.065 s') == 'nonfinite: state zc at t = 0.065 s'
    # with the lift-off share the peak ratio alone does not flag: a compression beyond the
    # static load keeps the wheel on the road; one step off the road does
    exact = {**metrics, 'tyre_liftoff_share_rear': 0.0, 'tyre_liftoff_share_front': 0.0}
    assert sweep.status_of(exact) == 'limit: deflection_front'
    assert sweep.status_of({**exact, 'tyre_liftoff_share_front': 1.7e-6}) == \
        'limit: deflection_front tyre_lift_front'


STUDY = ['--road', 'random', '--grid', 'plant_node.sprung_mass=450,550',
         '--grid', 'plant_node.unsprung_mass=27,33', '--seeds', '1:2', '--duration', '0.5']


@pytest.fixture(scope='module')
def local_study(tmp_path_factory):
    out = tmp_path_factory.mktemp('sweep') / 'local'
    res = halfcar('sweep', '--controllers', 'passive', 'pid', 'ipid', 'mfaflc', *STUDY,
                  '--out', out, '--workers', 2)
    assert res.returncode == 0, res.stderr
    return out, res


def test_a_local_study_writes_rows_summary_and_figures(local_study):
    out, res = local_study
    rows = rows_of(out / 'results.csv')
    assert len(rows) == 4 * 2 * 2 * 2
    assert list(rows[0])[:6] == ['controller', 'road', 'seed', 'plant_node.sprung_mass',
                                 'plant_node.unsprung_mass', 'status']
    assert {r['status'] for r in rows} == {'ok'}
    assert [r['controller'] for r in rows[::8]] == ['passive', 'pid', 'ipid', 'mfaflc']
    summary = (out / 'summary.md').read_text()
    for ctrl in ('passive', 'pid', 'ipid', 'mfaflc'):
        assert f'| {ctrl} | 8 | 0 | 0 | 0 |' in summary
    assert (out / 'figures' / 'worst_tyre_load_mass_grid.png').stat().st_size > 1000
    assert (out / 'figures' / 'distributions_comfort.png').stat().st_size > 1000
    assert (out / 'figures' / 'distributions_safety.png').stat().st_size > 1000
    assert 'vehicle-steps/s' in res.stdout


@pytest.mark.parametrize('index', [0, 11, 21, 30])   # one row of each controller
def test_every_row_equals_halfcar_run_of_the_same_point(local_study, tmp_path, index):
    out, _ = local_study
    row = rows_of(out / 'results.csv')[index]
    mt = row['plant_node.unsprung_mass']
    single = halfcar('run', '--controller', row['controller'], '--road', 'random',
                     '--seed', row['seed'], '--duration', '0.5', '--out', tmp_path, '--json',
                     '--quiet', '--set', f'plant_node.sprung_mass={row["plant_node.sprung_mass"]}',
                     '--set', f'plant_node.unsprung_mass={mt}')
    assert single.returncode == 0, single.stderr
    metrics = json.loads(single.stdout[single.stdout.index('{'):])
    for key, value in metrics.items():
        assert float(row[key]) == pytest.approx(value, rel=METRICS_FLOAT_TOL, abs=1e-300), key


def _wait_for_rows(path: Path, n: int, proc, timeout: float = 120.0) -> int:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if path.exists():
            have = max(0, len(path.read_text().splitlines()) - 1)
            if have >= n:
                return have
        if proc.poll() is not None:
            break
        time.sleep(0.05)
    return 0


BIG = ['--controllers', 'passive', 'pid', '--road', 'bump', '--grid',
       'plant_node.sprung_mass=450,475,500,525,550', '--seeds', '1:12', '--duration', '20']
"""120 runs of 20 s (2.4e6 vehicle-steps, seconds on one worker after the first row): long
enough that an interruption lands mid-study on a fast, idle machine too."""


def test_ctrl_c_keeps_finished_rows_and_resume_completes_the_same_study(tmp_path):
    clean = halfcar('sweep', *BIG, '--out', tmp_path / 'clean', '--workers', 1, '--no-figures')
    assert clean.returncode == 0, clean.stderr
    out = tmp_path / 'cut'
    # as a non-interactive shell's `cmd &` starts it (CI's may): SIGINT inherited as ignored
    proc = subprocess.Popen(CLI + ['sweep', *BIG, '--out', str(out), '--workers', '1',
                                   '--no-figures'], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
    have = _wait_for_rows(out / 'results.csv', 1, proc)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert have >= 1, err
    assert proc.returncode == 130, err
    assert '--resume' in err
    kept = rows_of(out / 'results.csv')
    assert 1 <= len(kept) < 120
    again = halfcar('sweep', *BIG, '--out', out, '--workers', 1, '--no-figures')
    assert again.returncode == 2 and '--resume' in again.stderr
    resumed = halfcar('sweep', *BIG, '--out', out, '--workers', 1, '--no-figures', '--resume')
    assert resumed.returncode == 0, resumed.stderr
    assert (out / 'results.csv').read_text() == (tmp_path / 'clean' / 'results.csv').read_text()


def test_sigterm_mid_study_exits_143_and_keeps_the_finished_rows(tmp_path):
    out = tmp_path / 'term'
    proc = subprocess.Popen(CLI + ['sweep', *BIG, '--out', str(out), '--workers', '1',
                                   '--no-figures'], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    have = _wait_for_rows(out / 'results.csv', 1, proc)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert have >= 1, err
    assert proc.returncode == 143, err
    assert 'interrupted' in err and 'Traceback' not in err
    rows = (out / 'results.csv').read_text().splitlines()[1:]
    assert have <= len(rows) < 120


def _dask(*args):
    exe = Path(sys.executable).parent / 'dask'
    return subprocess.Popen([str(exe), *args], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)


@contextlib.contextmanager
def local_cluster(tmp_path, workers: int):
    """A `dask scheduler` and `workers` one-thread `dask worker` processes on loopback, every
    worker connected: yields (address, processes, the scheduler first); stops them all."""
    scheduler_file = tmp_path / 'scheduler.json'
    procs = [_dask('scheduler', '--host', '127.0.0.1', '--port', '0', '--no-dashboard',
                   '--scheduler-file', str(scheduler_file))]
    try:
        end = time.monotonic() + 60
        while not scheduler_file.exists() and time.monotonic() < end:
            time.sleep(0.1)
        address = json.loads(scheduler_file.read_text())['address']
        assert address.startswith('tcp://127.0.0.1:')
        for _ in range(workers):
            procs.append(_dask('worker', '--scheduler-file', str(scheduler_file), '--host',
                               '127.0.0.1', '--nthreads', '1', '--nworkers', '1',
                               '--no-dashboard', '--no-nanny'))
        from distributed import Client

        with Client(address, timeout='30s') as client:
            client.wait_for_workers(workers, timeout=60)
        yield address, procs
    finally:
        for p in procs:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGTERM)
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()


def test_a_real_distributed_cluster_gives_the_local_rows_even_when_a_worker_dies(tmp_path):
    """`dask scheduler` and two `dask worker` processes on loopback; one is killed mid-study."""
    with local_cluster(tmp_path, 2) as (address, procs):
        local = halfcar('sweep', *BIG, '--out', tmp_path / 'local', '--workers', 2,
                        '--no-figures')
        assert local.returncode == 0, local.stderr
        out = tmp_path / 'remote'
        proc = subprocess.Popen(CLI + ['sweep', *BIG, '--out', str(out), '--scheduler',
                                       address, '--no-figures'],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        have = _wait_for_rows(out / 'results.csv', 1, proc)
        assert procs[1].poll() is None
        os.killpg(procs[1].pid, signal.SIGKILL)
        _, err = proc.communicate(timeout=300)
        assert 1 <= have < 120, 'the worker must die mid-study for this test to mean anything'
        assert proc.returncode == 0, err
        assert (out / 'results.csv').read_text() == (tmp_path / 'local' / 'results.csv'
                                                     ).read_text()
