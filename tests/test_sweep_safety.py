"""Issue 21 (the sweep's study directory): a lock per study, a study's identity, prompt stops at
any size, pair grids, a lost scheduler, and the exit status of a study whose every row failed."""

import csv
import fcntl
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from halfcar_bringup.cli.main import main
from halfcar_bringup.studies import study_dir, sweep
from test_sweep import local_cluster

CLI = [sys.executable, '-m', 'halfcar_bringup.cli.main']
TINY = ['sweep', '--controllers', 'passive', '--road', 'bump', '--seeds', '1:2', '--duration',
        '0.1', '--workers', '1', '--no-figures', '--quiet']
"""Two runs of 0.1 s: a study in well under a second once compiled."""


def rows_of(path: Path) -> list[dict[str, str]]:
    with path.open(newline='') as f:
        return list(csv.DictReader(f))


def one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    return lines[0]


# -- item 3: one lock per study directory --------------------------------------------------------

def _hold_lock(out: Path):
    """What a running sweep holds: an exclusive flock on the study's lock file."""
    out.mkdir(parents=True, exist_ok=True)
    f = open(out / study_dir.LOCK, 'a+')
    fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
    return f


def test_a_sweep_into_a_study_another_is_writing_is_refused_with_one_line(tmp_path, capsys):
    out = tmp_path / 'study'
    held = _hold_lock(out)
    try:
        assert main([*TINY, '--out', str(out)]) == 2
    finally:
        held.close()
    line = one_line(capsys.readouterr().err)
    assert 'another halfcar' in line and str(out) in line
    assert not (out / 'results.csv').exists()


def test_two_sweeps_started_together_into_one_out_one_is_refused(tmp_path):
    out = tmp_path / 'study'
    args = [*TINY[:6], '1:200', *TINY[7:], '--out', str(out)]
    procs = [subprocess.Popen(CLI + args, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True) for _ in range(2)]
    outs = [p.communicate(timeout=300) for p in procs]
    codes = sorted(p.returncode for p in procs)
    assert codes == [0, 2], outs
    refused = [e for p, (_, e) in zip(procs, outs) if p.returncode == 2][0]
    line = one_line(refused)
    # refused at the lock while the other runs; or, should it have finished first, as a study
    assert 'another halfcar' in line or 'holds a study' in line, line
    rows = rows_of(out / 'results.csv')
    assert [r['seed'] for r in rows] == [str(s) for s in range(1, 201)]


def test_compare_into_an_out_a_sweep_is_writing_is_refused(tmp_path, capsys):
    out = tmp_path / 'cmp'
    held = _hold_lock(out)
    try:
        assert main(['compare', '--controllers', 'passive', '--roads', 'bump', '--out', str(out),
                     '--no-figures', '--jobs', '1']) == 2
    finally:
        held.close()
    assert 'another halfcar' in one_line(capsys.readouterr().err)
    assert not (out / 'passive_bump').exists()


def test_the_lock_is_released_when_the_sweep_ends(tmp_path):
    out = tmp_path / 'study'
    assert main([*TINY, '--out', str(out)]) == 0
    assert not (out / study_dir.LOCK).exists()   # removed by its holder, as a bag's lock
    _hold_lock(out).close()   # would raise BlockingIOError if still held


# -- item 4: a study's identity --------------------------------------------------------------------

@pytest.mark.parametrize('change, needle', [
    (['--duration', '0.2'], 'duration'),
    (['--seeds', '1:3'], 'seeds'),
    (['--road', 'sine'], 'road'),
    (['--grid', 'plant_node.sprung_mass=450,500'], 'grid'),
    (['--set', 'plant_node.sprung_mass=480'], 'plant_node.sprung_mass'),
    (['--controllers', 'pid'], 'controllers'),
])
def test_resume_of_a_different_study_is_refused_naming_the_difference(tmp_path, capsys, change,
                                                                       needle):
    out = tmp_path / 'study'
    assert main([*TINY, '--out', str(out)]) == 0
    before = (out / 'results.csv').read_text()
    assert json.loads((out / 'study.json').read_text())['road'] == 'bump'
    capsys.readouterr()
    assert main([*TINY, '--out', str(out), '--resume', *change]) == 2
    line = one_line(capsys.readouterr().err)
    assert needle in line and 'another --out' in line
    assert (out / 'results.csv').read_text() == before


def test_resume_of_the_same_study_is_accepted(tmp_path):
    out = tmp_path / 'study'
    assert main([*TINY, '--out', str(out)]) == 0
    before = (out / 'results.csv').read_text()
    assert main([*TINY, '--out', str(out), '--resume']) == 0
    assert (out / 'results.csv').read_text() == before


# -- item 6: stop at any size, memory independent of the runs planned ------------------------------

def _rss_kb(pid: int) -> int:
    for line in Path(f'/proc/{pid}/status').read_text().splitlines():
        if line.startswith('VmRSS:'):
            return int(line.split()[1])
    raise AssertionError('no VmRSS')


def _start_and_stop(out: Path, seeds: str, sig=signal.SIGINT, rows: int = 20):
    proc = subprocess.Popen(CLI + ['sweep', '--controllers', 'passive', '--road', 'bump',
                                   '--seeds', seeds, '--duration', '0.1', '--out', str(out),
                                   '--workers', '1', '--no-figures', '--quiet'],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    end = time.monotonic() + 120
    path = out / 'results.csv'
    while time.monotonic() < end and proc.poll() is None:
        if path.exists() and len(path.read_text().splitlines()) > rows:
            break
        time.sleep(0.05)
    try:
        rss = _rss_kb(proc.pid)
        sent = time.monotonic()
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
        return proc.returncode, err, rss, time.monotonic() - sent
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()


def test_memory_does_not_grow_with_the_runs_planned_and_a_million_run_study_stops(tmp_path):
    code4, err4, rss4, _ = _start_and_stop(tmp_path / 'e4', '1:10000')
    code6, err6, rss6, stop_s = _start_and_stop(tmp_path / 'e6', '1:1000000', signal.SIGTERM)
    assert (code4, code6) == (130, 143), (err4, err6)
    assert 'interrupted' in err6 and 'Traceback' not in err6
    assert rss6 - rss4 < 40_000, f'RSS {rss4} kB for 1e4 planned runs, {rss6} kB for 1e6'
    assert stop_s < 10, stop_s   # 2 s is the aim (measured: docs/sweep.md); 10 under CI load


def test_sigint_during_a_long_run_stops_promptly_and_says_what_is_true(tmp_path):
    """One MFAFLC run of 3600 s (6 s of work on an idle core): SIGINT before its row exists."""
    out = tmp_path / 'long'
    proc = subprocess.Popen(CLI + ['sweep', '--controllers', 'mfaflc', '--road', 'random',
                                   '--duration', '3600', '--out', str(out), '--workers', '1',
                                   '--no-figures', '--quiet'],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    end = time.monotonic() + 60
    while not (out / 'study.json').exists() and time.monotonic() < end and proc.poll() is None:
        time.sleep(0.05)
    time.sleep(0.5)
    try:
        sent = time.monotonic()
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
        stop_s = time.monotonic() - sent
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 130, err
    assert stop_s < 10, stop_s
    line = one_line(err)
    assert 'no run had finished' in line and 'the finished runs are in' not in line, line
    assert not (out / 'results.csv').exists()


# -- item 7: the documented pair syntax ------------------------------------------------------------

def test_a_pair_grid_value_runs_like_run_set(tmp_path):
    out = tmp_path / 'pair'
    assert main([*TINY, '--grid', 'plant_node.unsprung_mass=[27,33],30', '--out', str(out)]) == 0
    rows = rows_of(out / 'results.csv')
    assert [r['plant_node.unsprung_mass'] for r in rows] == ['[27, 33]'] * 2 + ['30'] * 2
    assert {r['status'] for r in rows} == {'ok'}


def test_a_study_whose_every_row_failed_exits_1_with_one_line(tmp_path, capsys):
    out = tmp_path / 'failing'
    out.mkdir()
    (out / 'bags').write_text('not a folder, and not ours to delete\n')
    assert main([*TINY, '--bags', '--out', str(out)]) == 1
    line = one_line(capsys.readouterr().err)
    assert 'every run' in line and 'failed' in line
    assert {r['status'][:7] for r in rows_of(out / 'results.csv')} == {'failed:'}
    assert (out / 'bags').read_text() == 'not a folder, and not ours to delete\n'


# -- minor ones ------------------------------------------------------------------------------------

def test_grid_and_set_of_one_parameter_is_refused(tmp_path, capsys):
    assert main([*TINY, '--grid', 'plant_node.sprung_mass=450,500', '--set',
                 'plant_node.sprung_mass=480', '--out', str(tmp_path / 's')]) == 2
    line = one_line(capsys.readouterr().err)
    assert 'plant_node.sprung_mass' in line and '--set' in line and '--grid' in line
    assert not (tmp_path / 's').exists()


def test_a_last_seed_beyond_road_nodes_table_is_refused_before_anything_runs(tmp_path, capsys):
    """`Study.validate` checks the last seed as the tasks take it (`RunSpec.with_seed`):
    a first seed in range and a last one beyond it is one line, and nothing is written."""
    top = 2**31 - 1
    args = list(TINY)
    args[args.index('1:2')] = f'{top - 1}:{top + 1}'
    assert main([*args, '--out', str(tmp_path / 's')]) == 2
    line = one_line(capsys.readouterr().err)
    assert f'road_node.seed = {top + 1} is not allowed' in line and 'integer in [0' in line
    assert not (tmp_path / 's').exists()


@pytest.mark.parametrize('address', ['inproc://x', 'tcp://', 'localhost', 'tcp://host:port'])
def test_a_malformed_scheduler_address_is_one_line_and_leaves_no_out(tmp_path, capsys, address):
    out = tmp_path / 'never'
    assert main([*TINY, '--scheduler', address, '--out', str(out)]) == 2
    line = one_line(capsys.readouterr().err)
    assert f'--scheduler {address}' in line and 'tcp://HOST:PORT' in line
    assert not out.exists()


def test_an_unreachable_scheduler_leaves_no_out(tmp_path, capsys):
    out = tmp_path / 'never'
    assert main([*TINY, '--scheduler', 'tcp://127.0.0.1:9', '--out', str(out)]) == 2
    assert 'cannot connect' in one_line(capsys.readouterr().err)
    assert not out.exists()


def test_an_fft_peak_of_a_record_shorter_than_its_band_is_not_nonfinite():
    metrics = {'heave_acc_rms_mps2': 0.1, 'heave_acc_fft_peak_hz': math.nan,
               'heave_acc_fft_peak_mps2': math.nan}
    assert sweep.status_of(metrics) == 'ok'
    assert sweep.status_of({**metrics, 'heave_acc_rms_mps2': math.nan}).startswith('nonfinite')


def test_a_short_run_row_is_ok(tmp_path):
    out = tmp_path / 'short'
    assert main([*TINY, '--out', str(out)]) == 0
    assert {r['status'] for r in rows_of(out / 'results.csv')} == {'ok'}


# -- item 9: a scheduler lost mid-sweep ----------------------------------------------------------

LOST = ['sweep', '--controllers', 'passive', '--road', 'bump', '--seeds', '1:60', '--duration',
        '20', '--no-figures', '--quiet']
"""60 runs of 20 s on one Dask worker thread: the scheduler dies after the first rows."""


def test_a_scheduler_lost_mid_sweep_is_one_line_and_resume_completes_the_study(tmp_path):
    with local_cluster(tmp_path, 1) as (address, procs):
        out = tmp_path / 'remote'
        proc = subprocess.Popen(CLI + [*LOST, '--out', str(out), '--scheduler', address],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        end = time.monotonic() + 120
        while time.monotonic() < end and proc.poll() is None:
            if (out / 'results.csv').exists() and len(
                    (out / 'results.csv').read_text().splitlines()) > 1:
                break
            time.sleep(0.05)
        os.killpg(procs[0].pid, signal.SIGKILL)
        procs[0].wait()
        try:
            _, err = proc.communicate(timeout=120)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.communicate()
        kept = rows_of(out / 'results.csv')
        assert 1 <= len(kept) < 60, 'the scheduler must die mid-study for this test to mean it'
        assert proc.returncode == 1, err
        line = one_line(err)
        assert 'lost the scheduler' in line and '--resume' in line and f'{len(kept)} of 60' in line
    resumed = subprocess.run(CLI + [*LOST, '--out', str(out), '--resume', '--workers', '1'],
                             capture_output=True, text=True, timeout=300)
    assert resumed.returncode == 0, resumed.stderr
    assert [r['seed'] for r in rows_of(out / 'results.csv')] == [str(s) for s in range(1, 61)]


def test_an_out_holding_a_users_report_is_refused_and_kept(tmp_path, capsys):
    out = tmp_path / 'mine'
    out.mkdir()
    (out / 'report.html').write_text('my own report')
    (out / 'summary.md').write_text('my summary')
    assert main([*TINY, '--out', str(out)]) == 2
    line = one_line(capsys.readouterr().err)
    assert 'report.html' in line and 'summary.md' in line and 'choose another --out' in line
    assert (out / 'report.html').read_text() == 'my own report'
    assert sorted(p.name for p in out.iterdir()) == ['report.html', 'summary.md']
