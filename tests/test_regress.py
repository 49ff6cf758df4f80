"""``halfcar replay --open-loop`` and ``halfcar regress`` as a CI gate (issue 23).

The exit status means something (0 within tolerance, 1 beyond, 2 bad input);
a folder of bags is checked bag by bag, one damaged bag failing with its
reason while the others are still checked; the JUnit XML has the shape the
schema pytest's ``--junitxml`` follows (junit-10.xsd) requires; ``regress
--update`` regenerates the bags of halfcar run, byte for byte, and only those.
"""

import io
import json
import os
import re
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import pytest
import yaml

from halfcar_bringup.cli import main as cli
from halfcar_bringup.run.ros_params import write_parameters_file
from halfcar_bringup.run.spec import RunSpec
from halfcar_controller import registry

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = ROOT / 'bags' / 'reference'
KP = {s.name: s for s in registry.get('pid').parameters}['kp'].default


def halfcar(*argv) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        try:
            status = cli.main([str(a) for a in argv])
        except SystemExit as exc:   # argparse's errors (cli.Parser: one line, status 2)
            status = exc.code
    return status, out.getvalue(), err.getvalue()


def copy_bags(dst: Path, *names) -> Path:
    dst.mkdir(parents=True, exist_ok=True)
    for n in names:
        shutil.copytree(REFERENCE / n, dst / n)
    return dst


def strip_metadata(bag: Path) -> Path:
    """The bag as ``ros2 bag record`` leaves it: no halfcar custom_data."""
    meta = bag / 'metadata.yaml'
    doc = yaml.safe_load(meta.read_text())
    doc['rosbag2_bagfile_information'].pop('custom_data')
    meta.write_text(yaml.safe_dump(doc))
    return bag


# -- replay --open-loop: the exit status -----------------------------------------------------------

def test_the_issues_command_exits_1_naming_step_wheel_and_size():
    status, out, err = halfcar('replay', REFERENCE / 'mfaflc_bump', '--controller', 'pid',
                               '--open-loop', '--tolerance', '1e-6')
    assert status == 1, err
    assert 'max_abs_force_difference_front_N  553.025' in out
    lines = err.strip().splitlines()
    assert len(lines) == 1, lines
    assert 'beyond tolerance: first differing step 2 (t = 0.002 s), front wheel, +0.00786' in \
        lines[0] and 'tolerance 1e-06 N' in lines[0]


def test_the_same_controller_exits_0_and_rms_tolerance_is_a_second_bound():
    bag = REFERENCE / 'pid_sine'
    assert halfcar('replay', bag, '--controller', 'pid', '--open-loop')[0] == 0
    kp = f'pid_node.kp={KP * 1.01!r}'
    status, out, err = halfcar('replay', bag, '--controller', 'pid', '--open-loop', '--json',
                               '--set', kp)
    report = json.loads(out)
    largest = max(report['max_abs_force_difference_front_N'],
                  report['max_abs_force_difference_rear_N'])
    rms = report['rms_force_difference_front_N']
    assert status == 1 and 0 < rms < largest
    within = ['--tolerance', largest * 1.001]
    assert halfcar('replay', bag, '--controller', 'pid', '--open-loop', '--set', kp,
                   *within)[0] == 0
    status, _, err = halfcar('replay', bag, '--controller', 'pid', '--open-loop', '--set', kp,
                             *within, '--rms-tolerance', rms / 2)
    assert status == 1 and 'RMS force difference' in err and len(err.splitlines()) == 1


@pytest.mark.parametrize('argv, needle', [
    (['--tolerance', '-1'], "--tolerance: '-1' is not allowed: expected a finite number of "
                            'newtons >= 0'),
    (['--tolerance', 'nan'], "--tolerance: 'nan' is not allowed"),
    (['--rms-tolerance', 'inf'], "--rms-tolerance: 'inf' is not allowed"),
    (['--tolerance', 'x'], "--tolerance: 'x' is not allowed: expected a finite number"),
])
def test_a_bad_tolerance_is_one_line_and_exit_2(argv, needle):
    for command in (['replay', REFERENCE / 'pid_sine', '--controller', 'pid', '--open-loop'],
                    ['regress', REFERENCE]):
        status, out, err = halfcar(*command, *argv)
        assert status == 2 and out == '' and len(err.splitlines()) == 1 and needle in err, err


# -- regress ---------------------------------------------------------------------------------------

def test_unchanged_controllers_pass_every_reference_bag_and_a_one_percent_gain_fails():
    status, out, err = halfcar('regress', REFERENCE)
    assert status == 0, err
    rows = [line.split() for line in out.splitlines()[1:-1]]
    assert len(rows) == 12 and all(r[-1] == 'pass' for r in rows)
    assert out.splitlines()[-1].startswith('12 bags: 12 passed, 0 beyond tolerance')
    status, out, err = halfcar('regress', REFERENCE, '--json', '--set',
                               f'pid_node.kp={KP * 1.01!r}')
    assert status == 1
    results = {r['bag']: r for r in json.loads(out)}
    failed = sorted(b for b, r in results.items() if r['result'] != 'pass')
    assert failed == ['pid_bump', 'pid_random', 'pid_sine']
    assert all(results[b]['result'] == 'FAIL' for b in failed)
    assert len(err.splitlines()) == 3 and 'pid_sine: FAIL: first differing step' in err


def test_each_bag_is_replayed_with_the_controller_it_names_or_the_one_given(tmp_path):
    folder = copy_bags(tmp_path / 'bags', 'pid_bump', 'ipid_bump')
    status, out, _ = halfcar('regress', folder, '--json')
    assert status == 0
    assert [r['controller'] for r in json.loads(out)] == ['ipid', 'pid']
    status, out, _ = halfcar('regress', folder, '--json', '--controller', 'pid')
    assert status == 1
    assert {r['bag']: r['result'] for r in json.loads(out)} == {'ipid_bump': 'FAIL',
                                                                  'pid_bump': 'pass'}


def test_a_damaged_bag_fails_with_its_reason_and_the_others_are_still_checked(tmp_path):
    folder = copy_bags(tmp_path / 'bags', 'passive_bump', 'pid_bump', 'pid_sine')
    mcap = folder / 'pid_bump' / 'pid_bump_0.mcap'
    data = bytearray(mcap.read_bytes())
    mcap.write_bytes(bytes(data[:len(data) // 2]))   # cut in half
    (folder / 'nested').mkdir()
    shutil.copytree(REFERENCE / 'ipid_sine', folder / 'nested' / 'ipid_sine')
    (folder / 'nested' / 'ipid_sine' / 'metadata.yaml').write_text('{not: yaml: at all')
    junit = tmp_path / 'out' / 'regress.xml'
    status, out, err = halfcar('regress', folder, '--junit', junit)
    assert status == 1
    verdicts = {line.split()[0]: line.split()[-1] for line in out.splitlines()[1:-1]}
    assert verdicts == {'nested/ipid_sine': 'ERROR', 'passive_bump': 'pass',
                        'pid_bump': 'ERROR', 'pid_sine': 'pass'}
    reasons = dict(re.findall(r'regress: (\S+): ERROR: (.*)', err))
    said = reasons['pid_bump'].replace(str(folder), 'BAGS')   # the path says "damaged" too
    assert 'no complete samples' in said and 'damaged: byte ' in said and 'cut short' in said, said
    assert 'metadata.yaml' in reasons['nested/ipid_sine'], reasons
    suite = ET.parse(junit).getroot().find('testsuite')
    assert suite.get('tests') == '4' and suite.get('failures') == '2'
    failures = {c.get('name'): c.find('failure') for c in suite.iter('testcase')}
    assert failures['passive_bump'] is None and failures['pid_sine'] is None
    assert failures['pid_bump'].get('type') == 'not checked'
    assert failures['pid_bump'].get('message') == reasons['pid_bump']


def test_a_bag_of_ros2_bag_record_needs_controller_and_takes_the_vehicle_from_params(tmp_path):
    spec = RunSpec.from_sources('pid', 'bump', 0.5, [{'plant_node': {'rate_hz': 500}}])
    assert halfcar('run', '--controller', 'pid', '--road', 'bump', '--duration', 0.5,
                   '--set', 'plant_node.rate_hz=500', '--out', tmp_path / 'bags',
                   '--quiet')[0] == 0
    bag = strip_metadata(tmp_path / 'bags' / 'pid_bump')
    (bag / 'foxglove_layout.json').unlink()
    params = write_parameters_file(tmp_path / 'params.yaml', spec.node_parameters())
    status, _, err = halfcar('regress', tmp_path / 'bags')
    assert status == 1 and 'names no controller' in err and '--controller' in err
    status, _, err = halfcar('regress', tmp_path / 'bags', '--controller', 'pid')
    assert status == 1 and 'pid_bump: FAIL' in err   # the nominal car's 1 kHz
    status, out, err = halfcar('regress', tmp_path / 'bags', '--controller', 'pid',
                               '--params', params)
    assert status == 0, err
    assert out.splitlines()[1].split()[-1] == 'pass'


def test_no_bags_or_no_folder_is_bad_input(tmp_path):
    status, _, err = halfcar('regress', tmp_path)
    assert status == 2 and 'no bags under it' in err
    status, _, err = halfcar('regress', tmp_path / 'missing')
    assert status == 2 and 'no such folder of bags' in err
    status, _, err = halfcar('regress', REFERENCE, '--set', 'pid_node.kp=-1')
    assert status == 2 and 'pid_node.kp' in err and len(err.splitlines()) == 1


# -- the JUnit XML against junit-10.xsd, the schema pytest's --junitxml output follows ----------

SUREFIRE_TIME = re.compile(r'(([0-9]{0,3},)*[0-9]{3}|[0-9]{0,3})*(\.[0-9]{0,3})?')
"""junit-10.xsd's SUREFIRE_TIME type (testsuite/@time, testsuites/@time)."""
SCHEMA = {   # element: (required attributes, optional attributes, allowed children)
    'testsuites': (set(), {'name', 'time', 'tests', 'failures', 'errors'}, {'testsuite'}),
    'testsuite': ({'name', 'tests', 'failures', 'errors'},
                  {'group', 'time', 'skipped', 'timestamp', 'hostname', 'id', 'package', 'file',
                   'log', 'url', 'version'},
                  {'testsuite', 'properties', 'testcase', 'system-out', 'system-err'}),
    'properties': (set(), set(), {'property'}),
    'property': ({'name', 'value'}, set(), set()),
    'testcase': ({'name'}, {'time', 'classname', 'group'},
                 {'skipped', 'errors', 'failure', 'rerunFailure', 'rerunError', 'flakyFailure',
                  'flakyError', 'system-out', 'system-err'}),
    'failure': (set(), {'type', 'message'}, set()),
    'skipped': (set(), {'type', 'message'}, set()),
    'errors': (set(), {'type', 'message'}, set()),
    'system-out': (set(), set(), set()),
    'system-err': (set(), set(), set()),
}
"""junit-10.xsd (pytest's testing/example_scripts/junit-10.xsd): each element's attributes
(``use="required"`` ones first) and the elements it may hold."""


def schema_problems(element, path='') -> list[str]:
    where = f'{path}/{element.tag}'
    if element.tag not in SCHEMA:
        return [f'{where}: not an element of junit-10.xsd']
    required, optional, children = SCHEMA[element.tag]
    problems = [f'{where}: lacks @{a}' for a in sorted(required - set(element.attrib))]
    problems += [f'{where}: @{a} is not in the schema'
                 for a in sorted(set(element.attrib) - required - optional)]
    if element.tag in ('testsuites', 'testsuite') and 'time' in element.attrib \
            and not SUREFIRE_TIME.fullmatch(element.get('time')):
        problems.append(f'{where}: @time {element.get("time")!r} is not a SUREFIRE_TIME')
    if not children and element.tag in ('property',) and (element.text or '').strip():
        problems.append(f'{where}: holds text')
    for child in element:
        if child.tag not in children:
            problems.append(f'{where}: may not hold <{child.tag}>')
        problems += schema_problems(child, where)
    return problems


def pytest_junit(tmp_path) -> ET.Element:
    """What pytest itself writes with --junitxml for a passing and a failing test."""
    (tmp_path / 'test_tiny.py').write_text('def test_ok():\n    pass\n\n\n'
                                           'def test_bad():\n    assert 1 == 2\n')
    xml = tmp_path / 'pytest.xml'
    env = dict(os.environ, PYTEST_DISABLE_PLUGIN_AUTOLOAD='1')   # ROS's launch_testing plugin
    r = subprocess.run([sys.executable, '-m', 'pytest', '-q', '-p', 'no:cacheprovider',
                        f'--junitxml={xml}', str(tmp_path / 'test_tiny.py')], cwd=tmp_path,
                       capture_output=True, text=True, timeout=120, env=env)
    assert xml.exists(), r.stdout[-2000:] + r.stderr[-2000:]
    return ET.parse(xml).getroot()


def test_the_junit_xml_follows_the_schema_and_pytests_own_shape(tmp_path):
    folder = copy_bags(tmp_path / 'bags', 'pid_bump', 'passive_sine')
    junit = tmp_path / 'regress.xml'
    status, _, _ = halfcar('regress', folder, '--junit', junit, '--controller', 'pid')
    assert status == 1
    text = junit.read_text(encoding='utf-8')
    assert text.startswith('<?xml version="1.0" encoding="utf-8"?>')
    ours = ET.fromstring(text)
    assert schema_problems(ours) == []
    theirs = pytest_junit(tmp_path)
    assert schema_problems(theirs) == []   # the checks pass pytest's own output too
    suite, their_suite = ours.find('testsuite'), theirs.find('testsuite')
    assert ours.tag == theirs.tag == 'testsuites' and len(ours) == 1
    assert set(suite.attrib) == set(their_suite.attrib)
    assert set(suite.find('testcase').attrib) == set(their_suite.find('testcase').attrib)
    cases = suite.findall('testcase')
    assert [c.get('name') for c in cases] == ['passive_sine', 'pid_bump']
    assert suite.get('tests') == '2' and suite.get('failures') == '1' and suite.get('errors') == '0'
    assert suite.get('failures') == str(sum(c.find('failure') is not None for c in cases))
    failure = cases[0].find('failure')
    assert failure.get('type') == 'beyond tolerance'
    assert failure.get('message').startswith('first differing step ')
    assert 'max_abs_force_difference_front_N' in failure.text
    assert cases[1].find('failure') is None
    assert all(SUREFIRE_TIME.fullmatch(c.get('time')) for c in cases)


# -- update ---------------------------------------------------------------------------------------

def files_of(bag: Path) -> dict[str, bytes]:
    return {f.name: f.read_bytes() for f in sorted(bag.iterdir())}


def test_update_regenerates_its_own_bags_byte_for_byte_and_leaves_others(tmp_path):
    folder = copy_bags(tmp_path / 'bags', 'pid_bump', 'passive_sine', 'ipid_random')
    before = {n: files_of(folder / n) for n in ('pid_bump', 'passive_sine', 'ipid_random')}
    foreign = copy_bags(tmp_path / 'bags' / 'theirs', 'pid_sine') / 'pid_sine'
    (foreign / 'notes.txt').write_text('not ours')
    strip_metadata(copy_bags(tmp_path / 'bags' / 'recorded', 'pid_random') / 'pid_random')
    foreign_before = files_of(foreign)
    status, out, err = halfcar('regress', '--update', folder)
    assert status == 1, err   # two bags not replaced: said, and the status says so
    lines = dict(line.split(': ', 1) for line in out.splitlines()[:-1])
    assert lines['pid_bump'] == lines['passive_sine'] == lines['ipid_random'] == \
        'identical (same bytes)'
    assert lines['theirs/pid_sine'].startswith('not replaced: holds other files (notes.txt)')
    assert lines['recorded/pid_random'].startswith('not replaced: no halfcar.controller')
    assert out.splitlines()[-1].startswith('3 of 5 bags regenerated, 0 changed on disk')
    for n, files in before.items():
        assert files_of(folder / n) == files, n
    assert files_of(foreign) == foreign_before
    # a deliberate change: update says what moved, then regress passes with it and fails without
    kp = f'pid_node.kp={KP * 1.01!r}'
    shutil.rmtree(tmp_path / 'bags' / 'theirs')
    shutil.rmtree(tmp_path / 'bags' / 'recorded')
    status, out, _ = halfcar('regress', '--update', folder, '--set', kp)
    assert status == 0
    lines = dict(line.split(': ', 1) for line in out.splitlines()[:-1])
    assert re.fullmatch(r'forces differ by up to front \S+ N, rear \S+ N, from step \d+',
                        lines['pid_bump']), lines
    assert lines['passive_sine'] == 'identical (same bytes)'
    assert halfcar('regress', folder, '--set', kp)[0] == 0
    assert halfcar('regress', folder)[0] == 1


def test_update_refuses_flags_that_belong_to_checking():
    for extra in (['--controller', 'pid'], ['--junit', 'x.xml'], ['--json'],
                  ['--rms-tolerance', '1']):
        status, _, err = halfcar('regress', '--update', REFERENCE, *extra)
        assert status == 2 and 'not allowed with --update' in err, extra


STUB_HALFCAR = '#!/usr/bin/env bash\necho "HALFCAR $*"\n'


def test_dev_sh_reference_and_make_sh_call_regress_update(tmp_path):
    venv = tmp_path / 'venv'
    (venv / 'bin').mkdir(parents=True)
    for name, text in (('halfcar', STUB_HALFCAR), ('python', '#!/usr/bin/env bash\nexit 3\n')):
        (venv / 'bin' / name).write_text(text)
        (venv / 'bin' / name).chmod(0o755)
    # dev.sh's stamp, computed as dev.sh computes it: the stand-in venv is set up already
    stamp = subprocess.run(
        ['bash', '-c', 'cat requirements.txt requirements-test.txt src/*/setup.py | cksum'],
        cwd=ROOT, capture_output=True, text=True, check=True).stdout
    (venv / '.halfcar-installed').write_text(stamp)
    env = {k: v for k, v in os.environ.items() if k != 'HALFCAR_CONSTRAINTS'}  # CI's 2nd leg
    r = subprocess.run(['bash', str(ROOT / 'dev.sh'), 'reference'], capture_output=True,
                       text=True, timeout=60, env={**env, 'HALFCAR_VENV': str(venv)})
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == 'HALFCAR regress --update bags/reference'
    r = subprocess.run(['bash', str(REFERENCE / 'make.sh')], capture_output=True, text=True,
                       timeout=60, env={**os.environ, 'HALFCAR': str(venv / 'bin' / 'halfcar')})
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == 'HALFCAR regress --update .'
