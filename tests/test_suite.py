"""``halfcar suite``: the frozen file, the cases, the invariant points, rows = single runs."""

from __future__ import annotations

import csv
import hashlib
import json
import math
import random
import subprocess
import sys

import numpy as np
import pytest

from halfcar_bringup.metrics.tone import ToneFit
from halfcar_bringup.studies.frequency import (body_frequencies, invariant_frequencies,
                                               passive_response, tone_speed)
from halfcar_bringup.studies.leaderboard import flagged, leaderboard, markdown
from halfcar_bringup.studies.suite import SuiteStudy, run_case
from halfcar_bringup.studies.suite_cases import (DEFAULT_SUITE, SuiteError, generate_v1,
                                                 load_suite, suite_yaml)
from halfcar_plant.model import VehicleParams
from halfcar_plant.rundata import RECORD_WIDTH, RunData

PAPER = ('passive', 'pid', 'ipid', 'mfaflc')


def halfcar(*args, check=True):
    proc = subprocess.run([sys.executable, '-m', 'halfcar_bringup.cli', *args],
                          capture_output=True, text=True, timeout=600)
    if check:
        assert proc.returncode == 0, proc.stderr
    return proc


def db(x, ref):
    return 20.0 * math.log10(x / ref)


# -- the file -----------------------------------------------------------------------------------

def test_the_shipped_file_is_what_the_generator_writes_byte_for_byte():
    assert DEFAULT_SUITE.read_text() == suite_yaml(generate_v1())


def test_the_tag_carries_the_files_hash_and_the_cases_are_those_of_the_docs():
    suite = load_suite()
    digest = hashlib.sha256(DEFAULT_SUITE.read_bytes()).hexdigest()
    assert suite.tag == f'halfcar-suite-v1@{digest[:12]}'
    assert suite.families == ('paper', 'iso8608', 'shapes', 'cars', 'frequency')
    iso = suite.select(['iso8608'])
    assert {(c.road['iso_class'], c.road['speed']) for c in iso} == {
        (k, v) for k in 'ABCDE' for v in (5.0, 15.0, 30.0)}
    assert len({c.road['seed'] for c in iso}) == 15 and all(c.duration >= 600 for c in iso)
    cars = suite.select(['cars'])
    assert len({(c.plant['sprung_mass'], c.plant['unsprung_mass']) for c in cars}) == 6
    assert sum(c.duration >= 600 for c in cars) == 6
    assert len(suite.cases) == 92


def test_a_changed_file_has_another_tag_and_bad_files_get_one_line(tmp_path):
    text = DEFAULT_SUITE.read_text()
    changed = tmp_path / 'changed.yaml'
    changed.write_text(text.replace('seed: 101', 'seed: 999'))
    assert load_suite(changed).tag != load_suite().tag
    bad = tmp_path / 'bad.yaml'
    bad.write_text('suite: x\nversion: 1\ncases:\n- {name: a, family: f, road: {}, speed: 3}\n')
    with pytest.raises(SuiteError, match='case 1: expected the keys'):
        load_suite(bad)
    with pytest.raises(SuiteError, match='cannot read'):
        load_suite(tmp_path / 'missing.yaml')


def test_the_suite_fixes_road_and_car_and_names_unknown_selections():
    suite = load_suite()
    with pytest.raises(SuiteError, match='fixes the road and the car'):
        suite.case('paper_bump').spec('pid', [{'plant_node': {'sprung_mass': 600.0}}])
    with pytest.raises(SuiteError, match="--family 'nope' is not in"):
        suite.select(['nope'])
    with pytest.raises(SuiteError, match="--case 'nope' is not in"):
        suite.select(cases=['nope'])
    spec = suite.case('pothole').spec('pid', [{'pid_node': {'kp': 20.0}}])
    assert spec.controller_values['kp'] == 20.0 and spec.road_values['bump_height'] == -0.04
    assert spec.window.bump


# -- frequencies and the tone fit ---------------------------------------------------------------

def test_invariant_and_body_frequencies_are_their_closed_forms():
    inv, body = invariant_frequencies(), body_frequencies()
    assert inv['wheel_hop'] == pytest.approx(math.sqrt(1e5 / 30.0) / (2 * math.pi), rel=1e-12)
    assert inv['travel_heave'] == pytest.approx(math.sqrt(1e5 / 280.0) / (2 * math.pi))
    assert inv['travel_pitch'] == pytest.approx(math.sqrt(1e5 / (910.0 / 4.5 + 30.0))
                                                / (2 * math.pi))
    ke = 1e4 * 1e5 / 1.1e5
    assert body['heave'] == pytest.approx(math.sqrt(2 * ke / 500.0) / (2 * math.pi))
    # the undamped linearised car's own eigenfrequencies (heave, pitch modes: the two lowest)
    from halfcar_plant.model import linearised
    Mm, _, K = linearised(VehicleParams())
    w = np.sort(np.sqrt(np.linalg.eigvals(np.linalg.solve(Mm, K)).real)) / (2 * math.pi)
    assert w[:2] == pytest.approx(sorted(body.values()), rel=0.02)   # series springs: approx.


def test_passive_prediction_meets_the_invariant_values_in_closed_form():
    """At wheel hop the body gets F_i = k_t z0_i: |z̈c| = 2 k_t / M (heave input) and
    |θ̈| = k_t (a + b) / J (pitch input); at the travel invariant |d| = (m_s + m_t) / m_s."""
    inv = invariant_frequencies()
    heave = passive_response(inv['wheel_hop'], 'heave')
    pitch = passive_response(inv['wheel_hop'], 'pitch')
    assert heave['heave_acc'][0] == pytest.approx(2e5 / 500.0, rel=1e-9)
    assert pitch['pitch_acc'][0] == pytest.approx(3e5 / 910.0, rel=1e-9)
    assert heave['pitch_acc'][0] < 1e-9 and pitch['heave_acc'][0] < 1e-9
    assert passive_response(inv['travel_heave'], 'heave')['deflection_front'][0] == \
        pytest.approx(280.0 / 250.0, rel=1e-9)
    assert passive_response(inv['travel_pitch'], 'pitch')['deflection_rear'][0] == \
        pytest.approx((910.0 / 4.5 + 30.0) / (910.0 / 4.5), rel=1e-9)


@pytest.mark.parametrize('f', [0.5, 3.0, 9.188815, 25.0])
def test_tone_speed_puts_the_rear_wheel_in_phase_or_in_anti_phase(f):
    for tone_input, frac in (('heave', 0.0), ('pitch', 0.5)):
        v = tone_speed(f, 3.0, tone_input)
        periods = 3.0 / v * f
        assert 0.5 <= v <= 60.0
        assert periods - math.floor(periods) == pytest.approx(frac, abs=1e-9)
        assert math.floor(periods) >= (1 if tone_input == 'heave' else 0)


def _blocks(t, signal, cuts):
    rec = np.zeros((t.size, RECORD_WIDTH))
    data = RunData.from_record(rec)
    data.t[:] = t
    data.road[:, 0] = 0.002 * np.sin(2 * np.pi * 2.0 * t)
    data.heave_acc[:] = signal
    return [data.slice(start=a, stop=b) for a, b in cuts]


def test_tone_fit_is_exact_for_a_tone_on_any_window_and_any_blocks():
    t = np.arange(0, 7.3, 1e-3)
    sig = 3.0 * np.sin(2 * np.pi * 2.0 * t + 0.7) + 0.4 + 0.5 * np.sin(2 * np.pi * 7.0 * t)
    results = []
    for cuts in ([(None, None)], [(None, 1.2345), (1.2345, 5.0), (5.0, None)]):
        fit = ToneFit(2.0, 1.1)
        for b in _blocks(t, sig, cuts):
            fit.write_block(b)
        results.append(fit.result())
    one, split = results
    # the 7 Hz tone leaks a little into a 6.2 s window of a 2 Hz fit: bounded, not exact
    assert one['fr_heave_acc_mps2_per_m'] == pytest.approx(3.0 / 0.002, rel=2e-3)
    assert one['fr_road_amplitude_m'] == pytest.approx(0.002, rel=1e-12)
    assert split['fr_heave_acc_mps2_per_m'] == pytest.approx(one['fr_heave_acc_mps2_per_m'],
                                                             rel=1e-12)
    pure = ToneFit(2.0, 1.1)
    for b in _blocks(t, 3.0 * np.sin(2 * np.pi * 2.0 * t + 0.7) + 0.4, [(None, None)]):
        pure.write_block(b)
    assert pure.result()['fr_heave_acc_mps2_per_m'] == pytest.approx(1500.0, rel=1e-9)


# -- physics the simulation must honour ---------------------------------------------------------

@pytest.fixture(scope='module')
def fr_rows():
    suite = load_suite()
    inv, body = invariant_frequencies(), body_frequencies()
    names = [f'fr_heave_{inv["wheel_hop"]:.3f}hz', f'fr_pitch_{inv["wheel_hop"]:.3f}hz',
             f'fr_heave_{body["heave"]:.3f}hz', f'fr_pitch_{body["pitch"]:.3f}hz',
             f'fr_heave_{inv["travel_heave"]:.3f}hz', f'fr_pitch_{inv["travel_pitch"]:.3f}hz']
    rows = {}
    for name in names:
        for c in PAPER:
            rows[c, name] = run_case(suite.case(name), c).metrics
    return names, rows


def test_at_wheel_hop_every_controller_gives_the_passive_body_response(fr_rows):
    (hop_h, hop_p, body_h, body_p, *_), rows = fr_rows
    for c in PAPER[1:]:
        assert abs(db(rows[c, hop_h]['fr_heave_acc_mps2_per_m'],
                      rows['passive', hop_h]['fr_heave_acc_mps2_per_m'])) < 0.5, c
        assert abs(db(rows[c, hop_p]['fr_pitch_acc_radps2_per_m'],
                      rows['passive', hop_p]['fr_pitch_acc_radps2_per_m'])) < 0.5, c
        # ... while at the body's own frequency each of them changes it by more than 1 dB
        assert abs(db(rows[c, body_h]['fr_heave_acc_mps2_per_m'],
                      rows['passive', body_h]['fr_heave_acc_mps2_per_m'])) > 1.0, c
        assert abs(db(rows[c, body_p]['fr_pitch_acc_radps2_per_m'],
                      rows['passive', body_p]['fr_pitch_acc_radps2_per_m'])) > 1.0, c


def test_at_the_travel_invariants_every_controller_gives_the_closed_form_travel(fr_rows):
    (*_, tr_h, tr_p), rows = fr_rows
    for c in PAPER:
        assert abs(db(rows[c, tr_h]['fr_deflection_front_m_per_m'], 280.0 / 250.0)) < 0.5, c
        assert abs(db(rows[c, tr_p]['fr_deflection_front_m_per_m'],
                      (910 / 4.5 + 30) / (910 / 4.5))) < 0.5, c


def test_the_simulated_passive_car_follows_its_sampled_data_linear_prediction():
    """Within 0.05 dB once the road held over each step (SPEC section 3) is in the model;
    without the hold the tyre load is off by up to 0.3 dB (the check can fail)."""
    suite = load_suite()
    worst_held, worst_plain = 0.0, 0.0
    for case in suite.select(['frequency'])[::3]:
        m = run_case(case, 'passive').metrics
        key, sig = (('fr_heave_acc_mps2_per_m', 'heave_acc') if case.tone_input == 'heave'
                    else ('fr_pitch_acc_radps2_per_m', 'pitch_acc'))
        held = passive_response(case.tone_hz, case.tone_input, dt=1e-3)
        plain = passive_response(case.tone_hz, case.tone_input)
        for k, s in ((key, sig), ('fr_tyre_load_front_n_per_m', 'tyre_load_front'),
                     ('fr_deflection_front_m_per_m', 'deflection_front')):
            worst_held = max(worst_held, abs(db(m[k], held[s][0])))
            worst_plain = max(worst_plain, abs(db(m[k], plain[s][0])))
    assert worst_held < 0.05
    assert worst_plain > 0.2


# -- the study ----------------------------------------------------------------------------------

def test_rows_equal_single_runs_of_the_same_case(tmp_path):
    suite = load_suite()
    rng = random.Random(20261220)
    short = [c.name for c in suite.cases if c.duration <= 20.0]
    names = rng.sample(short, 4) + ['iso_C_15mps']
    args = [a for n in names for a in ('--case', n)]
    halfcar('suite', '--controllers', 'mfaflc', 'pid', *args, '--out', str(tmp_path / 's'),
            '--quiet', '--no-figures')
    rows = list(csv.DictReader((tmp_path / 's' / 'suite.csv').open()))
    assert len(rows) == 3 * len(names) and {r['suite'] for r in rows} == {suite.tag}
    for row in rng.sample(rows, 4):
        got = json.loads(halfcar('run', '--controller', row['controller'], '--case',
                                 row['case'], '--no-bag', '--json', '--quiet').stdout)
        keys = [k for k in got if k in row]
        assert len(keys) > 30
        for k in keys:
            assert float(row[k]) == pytest.approx(float(got[k]), rel=0, abs=0, nan_ok=True), \
                (row['case'], k)
    summary = json.loads((tmp_path / 's' / 'suite.json').read_text())
    assert summary['suite'] == suite.tag and summary['sha256'] == suite.sha256
    assert summary['controllers'] == ['passive', 'mfaflc', 'pid']
    md = (tmp_path / 's' / 'suite.md').read_text()
    assert suite.tag in md and '| mfaflc |' in md


def test_bad_selections_and_settings_get_one_line(tmp_path):
    for args, text in ((['suite', '--family', 'nope'], "--family 'nope' is not in"),
                       (['suite', '--set', 'plant_node.sprung_mass=600', '--case', 'pothole'],
                        'fixes the road and the car'),
                       (['run', '--controller', 'pid', '--case', 'nope'], "--case 'nope'"),
                       (['run', '--controller', 'pid', '--case', 'pothole', '--duration', '3'],
                        '--duration is not allowed with --case')):
        proc = halfcar(*args, '--out', str(tmp_path / 'x'), check=False)
        assert proc.returncode == 2 and text in proc.stderr and proc.stderr.count('\n') == 1, \
            proc.stderr


def test_leaderboard_is_the_mean_percentage_and_counts_every_broken_limit():
    rows = [
        {'controller': 'passive', 'case': 'a', 'family': 'f', 'status': 'ok',
         'heave_acc_wk_rms_mps2': '2.0', 'deflection_ratio_front': '0.5',
         'deflection_ratio_rear': '0.4'},
        {'controller': 'passive', 'case': 'b', 'family': 'f', 'status': 'ok',
         'heave_acc_wk_rms_mps2': '4.0', 'deflection_ratio_front': '0.5',
         'deflection_ratio_rear': '0.8'},
        {'controller': 'x', 'case': 'a', 'family': 'f', 'status': 'ok',
         'heave_acc_wk_rms_mps2': '1.0', 'deflection_ratio_front': '0.5',
         'deflection_ratio_rear': '0.6'},
        {'controller': 'x', 'case': 'b', 'family': 'f', 'status': 'limit: tyre_lift_rear',
         'heave_acc_wk_rms_mps2': '5.0', 'deflection_ratio_front': '0.1',
         'deflection_ratio_rear': '0.4'},
    ]
    board = leaderboard(rows)
    x = board['f']['x']
    assert x['heave_acc_wk_rms_mps2'] == pytest.approx((-50.0 + 25.0) / 2)
    assert x['deflection_ratio'] == pytest.approx((20.0 - 50.0) / 2)   # the worse corner
    assert x['flagged'] == 1 and x['cases'] == 2
    assert board['f']['passive']['heave_acc_wk_rms_mps2'] == pytest.approx(3.0)
    flags = flagged(rows)
    assert flags == [('x', 'b', 'limit: tyre_lift_rear')]
    md = markdown(board, flags, 'tag')
    assert '| x | -12.5 %' in md and 'limit: tyre_lift_rear' in md


def test_identity_names_the_suite_and_every_case():
    suite = load_suite()
    study = SuiteStudy(suite, ('passive',), suite.select(['paper']))
    ident = study.identity()
    assert ident['suite'] == suite.tag
    assert ident['cases'] == ['paper_bump', 'paper_sine', 'paper_random']


def test_results_file_widens_its_header_and_drops_no_value(tmp_path):
    from halfcar_bringup.studies.study_dir import ResultsFile

    f = ResultsFile(tmp_path / 'r.csv', ('controller', 'case'))
    f.append([{'controller': 'p', 'case': 'a', 'status': 'ok', 'x': 1.0}])
    f.append([{'controller': 'p', 'case': 'b', 'status': 'ok', 'x': 2.0, 'fr_y': 3.0},
              {'controller': 'p', 'case': 'c', 'status': 'ok', 'z': 4.0}])
    rows = list(csv.DictReader((tmp_path / 'r.csv').open()))
    assert [r['case'] for r in rows] == ['a', 'b', 'c']
    assert rows[1]['fr_y'] == '3.0' and rows[2]['z'] == '4.0' and rows[0]['fr_y'] == ''
    again = ResultsFile(tmp_path / 'r.csv', ('controller', 'case'))
    again.load()
    assert again.done[('p', 'c')]['z'] == '4.0'


def test_frontier_sweeps_each_main_gain_and_its_default_is_the_suite_row(tmp_path):
    from halfcar_bringup.studies.frontier import FACTORS, main_gain

    halfcar('frontier', '--controllers', 'pid', 'mfaflc', '--case', 'paper_bump',
            '--out', str(tmp_path / 'f'), '--quiet')
    rows = list(csv.DictReader((tmp_path / 'f' / 'frontier.csv').open()))
    assert [r['controller'] for r in rows].count('passive') == 1
    for ctrl in ('pid', 'mfaflc'):
        name, default = main_gain(ctrl)
        mine = [r for r in rows if r['controller'] == ctrl]
        assert {r['parameter'] for r in mine} == {name}
        assert sorted(float(r['value']) for r in mine) == pytest.approx(
            sorted([default, *(default * f for f in FACTORS)]))
        at_default = next(r for r in mine if float(r['value']) == default)
        single = run_case(load_suite().case('paper_bump'), ctrl).metrics
        assert float(at_default['heave_acc_wk_rms_mps2']) == single['heave_acc_wk_rms_mps2']
        # the gain matters: the runs differ in comfort across the sweep
        wk = [float(r['heave_acc_wk_rms_mps2']) for r in mine]
        assert max(wk) > 1.01 * min(wk)
    page = (tmp_path / 'f' / 'report.html').read_text()
    assert page.count('<img ') == 1 and 'Frontier on paper_bump' in page


def test_tune_takes_the_suite_or_one_family_of_it_as_its_cases():
    from halfcar_bringup.studies import tune

    suite = load_suite()
    got = tune.case_specs('suite:paper', 'pid', [{'pid_node': {'kp': 30.0}}])
    assert [n for n, _ in got] == ['paper_bump', 'paper_sine', 'paper_random']
    assert got[0][1] == suite.case('paper_bump').spec('pid', [{'pid_node': {'kp': 30.0}}])
    assert len(tune.case_specs('suite', 'passive', [])) == len(suite.cases)
    with pytest.raises(SuiteError, match="--family 'nope'"):
        tune.case_specs('suite:nope', 'pid', [])
    with pytest.raises(tune.TuneError, match='suite or suite:FAMILY'):
        tune.case_specs('gravel', 'pid', [])


def test_the_state_space_prediction_is_the_mass_matrix_one_and_lqr_follows_its_own():
    """Two derivations of the passive car agree (linear_model against model.linearised); the
    simulated LQR meets its state-feedback prediction within 1 dB over the band."""
    from halfcar_bringup.studies.frequency import closed_loop_response, lqr_feedback

    f = np.geomspace(0.5, 25.0, 9)
    for ti, sig in (('heave', 'heave_acc'), ('pitch', 'pitch_acc')):
        a = passive_response(f, ti, dt=1e-3)
        b = closed_loop_response(f, ti, dt=1e-3)
        for k in (sig, 'deflection_front', 'tyre_load_rear'):
            assert b[k] == pytest.approx(a[k], rel=1e-10)
    suite, K = load_suite(), lqr_feedback()
    for case in suite.select(['frequency'])[1::6]:
        m = run_case(case, 'lqr').metrics
        pred = closed_loop_response(case.tone_hz, case.tone_input, K, dt=1e-3)
        key, sig = (('fr_heave_acc_mps2_per_m', 'heave_acc') if case.tone_input == 'heave'
                    else ('fr_pitch_acc_radps2_per_m', 'pitch_acc'))
        assert abs(db(m[key], pred[sig][0])) < 1.0, case.name
        assert abs(db(m['fr_deflection_front_m_per_m'], pred['deflection_front'][0])) < 1.0


def test_an_out_holding_a_users_files_is_refused_and_its_files_are_kept(tmp_path):
    out = tmp_path / 'mine'
    out.mkdir()
    (out / 'report.html').write_text('my own report')
    (out / 'notes.txt').write_text('my notes')
    for cmd in (['suite', '--case', 'pothole'], ['frontier', '--controllers', 'pid',
                                                 '--case', 'pothole']):
        proc = halfcar(*cmd, '--out', str(out), '--quiet', '--no-figures', check=False)
        assert proc.returncode == 2 and proc.stderr.count('\n') == 1, proc.stderr
        assert 'report.html' in proc.stderr and 'choose another --out' in proc.stderr
    assert (out / 'report.html').read_text() == 'my own report'
    assert sorted(p.name for p in out.iterdir()) == ['notes.txt', 'report.html']
    # a suite's own directory is not "a user's": --resume completes it
    own = tmp_path / 'own'
    halfcar('suite', '--case', 'pothole', '--out', str(own), '--quiet', '--no-figures')
    halfcar('suite', '--case', 'pothole', '--out', str(own), '--quiet', '--no-figures',
            '--resume')


def test_two_suites_started_together_into_one_out_one_is_refused(tmp_path):
    out = tmp_path / 's'
    argv = [sys.executable, '-m', 'halfcar_bringup.cli', 'suite', '--controllers', 'mfaflc',
            '--family', 'paper', '--family', 'shapes', '--out', str(out), '--quiet',
            '--no-figures']
    procs = [subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for _ in range(2)]
    outs = [p.communicate(timeout=600) for p in procs]
    assert sorted(p.returncode for p in procs) == [0, 2], outs
    refused = next(e for p, (_, e) in zip(procs, outs) if p.returncode == 2)
    assert refused.count('\n') == 1
    assert 'another halfcar' in refused or 'holds a study' in refused, refused
    rows = list(csv.DictReader((out / 'suite.csv').open()))
    assert sorted((r['controller'], r['case']) for r in rows) == sorted(
        (c, case.name) for c in ('passive', 'mfaflc')
        for case in load_suite().select(['paper', 'shapes']))


@pytest.mark.parametrize('cmd', [['suite', '--case', 'pothole'],
                                 ['frontier', '--controllers', 'pid', '--case', 'pothole']])
def test_workers_beyond_the_cores_are_one_line_for_the_suite_and_the_frontier(tmp_path, cmd):
    proc = halfcar(*cmd, '--workers', '999', '--out', str(tmp_path / 'x'), check=False)
    assert proc.returncode == 2 and proc.stderr.count('\n') == 1, proc.stderr
    assert '--workers 999 is not allowed: expected 1 to' in proc.stderr
    assert not (tmp_path / 'x').exists()
