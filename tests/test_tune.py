"""``halfcar tune``: ranges checked, limits as constraints, a study that survives a kill."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import pytest
import yaml

from halfcar_bringup.cli import main as cli
from halfcar_bringup.run.executors import LocalExecutor
from halfcar_bringup.run.param_files import load_params_file
from halfcar_bringup.run.runner import Sinks, run
from halfcar_bringup.run.spec import RunSpec
from halfcar_bringup.studies import tune
from halfcar_bringup.studies.tune_report import feasible
from halfcar_bringup.studies.tune_store import JOURNAL, counted, run_tune

optuna = pytest.importorskip('optuna')

PID_RANGES = ('pid_node.kp=1:2000:log', 'pid_node.ki=0.1:2000:log')


def pid_study(part='presets', objectives=(tune.Objective(tune.DEFAULT_OBJECTIVE),), **kw):
    return tune.TuneStudy('pid', tuple(tune.parse_range(r, 'pid') for r in PID_RANGES),
                          tuple(objectives), part, **kw)


def load(out):
    storage = optuna.storages.JournalStorage(
        optuna.storages.journal.JournalFileBackend(str(out / JOURNAL)))
    return optuna.load_study(study_name='halfcar-tune', storage=storage).get_trials()


@pytest.mark.parametrize('text,words', [
    ('pid_node.kp', 'expected NODE.PARAM=LOW:HIGH[:log]'),
    ('pid_node.kp=1:2:lin', 'expected NODE.PARAM=LOW:HIGH[:log]'),
    ('ipid_node.kp=1:2', "node 'ipid_node' is not in a pid run"),
    ('pid_node.gamma=1:2', "pid_node has no parameter 'gamma'"),
    ('pid_node.kp=-1:20', 'expected 0 <= LOW < HIGH <= 10000 (the range of pid_node.kp)'),
    ('pid_node.kp=5:5', 'expected 0 <= LOW < HIGH'),
    ('pid_node.kp=0:5:log', 'LOW > 0 for :log'),
    ('pid_node.travel_protection=0:1', 'not a tunable number'),
])
def test_a_bad_range_is_one_line_naming_it(text, words, tmp_path, capsys):
    status = cli.main(['tune', '--controller', 'pid', '--param', text, '--trials', '2',
                       '--out', str(tmp_path / 'o')])
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2 and len(err) == 1 and words in err[0], err
    assert not (tmp_path / 'o').exists()


def test_tune_improves_pids_preset_score_within_every_limit_on_eight_trials(tmp_path):
    """Budget: 8 trials (the paper's gains first, then TPE's start-up draws), 3 presets
    each.  Score: mean over the presets of the Wk-weighted RMS heave acceleration as a
    ratio to the passive car's on the same preset."""
    study = pid_study()
    finished, s, best = run_tune(study, tmp_path, 8, workers=2, figures=True,
                                 check_part='presets')
    trials = s.get_trials()
    default = trials[0]
    assert finished and default.user_attrs.get('default') and len(trials) == 8
    assert default.params == {'pid_node.kp': 18.1409, 'pid_node.ki': 18.1413}
    assert best is not None and feasible(best) and best.values[0] < default.values[0]
    assert all(c <= 0.0 for c in best.user_attrs['constraints'])
    # the parameter file is what halfcar run --params takes, and gives the trial's runs
    params = load_params_file(str(tmp_path / 'best.yaml'))
    spec = RunSpec.from_sources('pid', 'bump', None, [params])
    assert spec.controller_values['kp'] == best.params['pid_node.kp']
    m = run(spec, Sinks()).metrics
    assert m['heave_acc_wk_rms_mps2'] == best.user_attrs['cases']['bump'][
        'heave_acc_wk_rms_mps2']
    text = (tmp_path / 'tuned_vs_default.md').read_text()
    assert '| random |' in text and 'tuned' in text
    assert (tmp_path / 'figures' / 'history.png').stat().st_size > 1000


def test_several_objectives_take_nsga2_and_draw_the_front(tmp_path):
    objectives = (tune.Objective('heave_acc_wk_rms_mps2'),
                  tune.Objective('pitch_rate_peak_degps'))
    study = pid_study('bump', objectives)
    finished, s, best = run_tune(study, tmp_path, 5, workers=1, check_part='bump')
    assert finished and isinstance(s.sampler, optuna.samplers.NSGAIISampler)
    assert best is not None and len(best.values) == 2
    rows = (tmp_path / 'pareto.csv').read_text().splitlines()
    assert len(rows) >= 2 and (tmp_path / 'figures' / 'pareto.png').is_file()


def test_a_changed_command_is_refused_in_the_same_directory(tmp_path, capsys):
    base = ['tune', '--controller', 'pid', '--param', PID_RANGES[0], '--part', 'bump',
            '--trials', '1', '--out', str(tmp_path), '--no-figures', '--quiet',
            '--check-part', 'bump']
    assert cli.main(base) == 0
    capsys.readouterr()
    status = cli.main([*base[:4], 'pid_node.kp=1:50', *base[5:]])
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2 and len(err) == 1 and 'is a different study' in err[0], err
    more = list(base)
    more[more.index('--trials') + 1] = '2'
    assert cli.main(more) == 0   # a bigger budget extends the study
    assert sum(counted(t) for t in load(tmp_path)) == 2


TRIALS = 100
"""The budget of `COMMAND`: a PID trial on the sine road takes ~25 ms (the whole command of 40
trials 1.6 s, start-up included), so 7, the budget before, could all end between two looks at
the journal on a loaded machine, and the SIGKILL test found no trial to cut (seen once in CI,
2026-12-21); 100 leave it a few seconds."""
COMMAND = [sys.executable, '-m', 'halfcar_bringup.cli.main', 'tune', '--controller', 'pid',
           '--param', PID_RANGES[0], '--param', PID_RANGES[1], '--part', 'sine',
           '--trials', str(TRIALS), '--workers', '1', '--no-figures', '--quiet',
           '--check-part', 'bump']


def test_sigkill_mid_study_then_the_same_command_loses_and_repeats_nothing(tmp_path):
    cmd = [*COMMAND, '--out', str(tmp_path)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 240
    before = []
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.05)
            if not (tmp_path / JOURNAL).exists():
                continue
            try:
                before = load(tmp_path)
            except (KeyError, ValueError):   # the study not created yet
                continue
            if sum(counted(t) for t in before) >= 2 and before[-1].state.name == 'RUNNING':
                proc.send_signal(signal.SIGKILL)
                break
    finally:
        proc.kill()
        proc.wait()
    assert proc.returncode == -signal.SIGKILL, 'the study ended before it could be killed'
    at_kill = load(tmp_path)
    done_at_kill = {t.number: (t.params, t.values) for t in at_kill if counted(t)}
    killed = [t.number for t in at_kill if t.state.name == 'RUNNING']
    assert 2 <= len(done_at_kill) < TRIALS
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    after = load(tmp_path)
    final = [t for t in after if counted(t)]
    assert len(final) == TRIALS                                   # nothing lost
    for n, (params, values) in done_at_kill.items():              # nothing redone
        assert (after[n].params, after[n].values) == (params, values)
    points = [tuple(sorted(t.params.items())) for t in final]
    assert len(set(points)) == len(points)                        # nothing repeated
    for n in killed:                                              # the cut trial: once more
        assert after[n].state.name == 'FAIL' and 'killed' in after[n].user_attrs
        retries = [t for t in final if t.user_attrs.get('retry_of') == n]
        assert len(retries) == 1   # with the values it had drawn (all, unless cut between)
        assert after[n].params.items() <= retries[0].params.items()
    assert not [t for t in after if t.state.name == 'RUNNING']


def test_two_workers_share_one_study(tmp_path):
    """Two processes of the same command: trials of 18 cases (the six cars), and a budget of
    20 of them, so that both are at work before it is spent: once the loop ran the plant
    across vehicles a trial took ~0.1 s, and with 4 the process that started first could take
    them all before the other had loaded its kernels (measured: 10 split 8 / 2, 20 split
    10 / 10, 13 / 7, 11 / 9)."""
    budget = 20
    cmd = [*COMMAND, '--out', str(tmp_path)]
    cmd[cmd.index('sine')] = 'grid'
    cmd[cmd.index(str(TRIALS))] = str(budget)
    procs = [subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
             for _ in range(2)]
    for p in procs:
        _, err = p.communicate(timeout=300)
        assert p.returncode == 0, err[-2000:]
    trials = load(tmp_path)
    final = [t for t in trials if counted(t)]
    assert budget <= len(final) <= budget + 1                     # at most one over
    assert len({t.user_attrs['worker'] for t in final}) == 2      # both did trials
    points = [tuple(sorted(t.params.items())) for t in final]
    assert len(set(points)) == len(points)
    assert yaml.safe_load((tmp_path / 'best.yaml').read_text())


def test_a_trials_cases_run_as_batches_give_each_cases_own_metrics():
    """`evaluate` hands the cases out as batches (several cars in one compiled loop); every
    case's metrics are bit for bit those of its run alone, in case order."""
    specs = tune.case_specs('grid', 'mfaflc', [])
    assert len(specs) > 2 * 2   # more cases than two batches of each of two workers
    with LocalExecutor(2) as executor:
        got, why = tune.evaluate(specs, executor)
    assert why is None
    alone = [run(spec, Sinks()).metrics for _, spec in specs]
    assert [sorted(m) for m in got] == [sorted(m) for m in alone]
    for g, a in zip(got, alone):
        assert all(g[k] == a[k] or (g[k] != g[k] and a[k] != a[k]) for k in a), \
            [k for k in a if g[k] != a[k]]
