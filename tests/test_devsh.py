"""dev.sh's set-up: a few lines of what it does, none of pip's or setuptools' warnings.

The install steps run against a stand-in virtual environment (its python answers ``-m pip``
with a wall of the warnings setuptools prints), so the test needs no network and no fresh
venv; the real first run on a fresh clone was measured by hand (docs/viewing.md).
"""

import os
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

STUB_PYTHON = r'''#!/usr/bin/env bash
if [ "$1" = -m ] && [ "$2" = pip ]; then
    echo "pip $*" >> "$(dirname "$0")/../pip-calls"
    for i in $(seq 40); do
        echo "SetuptoolsDeprecationWarning: BuildBackendWarning line $i" >&2
        echo "  !!"
    done
    case "$*" in
        *" -e "*) [ -z "${STUB_PIP_FAIL:-}" ] || { echo "ERROR: stub failure"; exit 1; } ;;
    esac
    exit 0
fi
exit 3
'''


def stub_venv(tmp_path: Path) -> Path:
    venv = tmp_path / 'venv'
    (venv / 'bin').mkdir(parents=True)
    for name, text in (('python', STUB_PYTHON),
                       ('halfcar', '#!/usr/bin/env bash\necho "FIRST RUN STARTS $*"\n')):
        path = venv / 'bin' / name
        path.write_text(text)
        path.chmod(0o755)
    return venv


def demo(venv: Path, **env) -> subprocess.CompletedProcess:
    return subprocess.run(['bash', str(ROOT / 'dev.sh'), 'demo', '--roads', 'bump'],
                          capture_output=True, text=True, timeout=60,
                          env={**os.environ, 'HALFCAR_VENV': str(venv), **env})


def test_first_setup_says_what_it_does_in_a_few_lines(tmp_path):
    venv = stub_venv(tmp_path)
    r = demo(venv)
    assert r.returncode == 0, r.stderr
    lines = (r.stderr + r.stdout).splitlines()
    before = lines[:next(i for i, line in enumerate(lines) if 'FIRST RUN STARTS' in line)]
    assert 3 <= len(before) <= 30, before
    assert all(line.startswith('dev.sh: ') for line in before), before
    assert not any('Warning' in line or '!!' in line for line in lines)
    assert r.stdout.strip() == 'FIRST RUN STARTS compare --out bags --force --roads bump'
    assert (venv / 'setup.log').read_text().count('BuildBackendWarning') == 4 * 40
    calls = (venv / 'pip-calls').read_text().splitlines()
    assert len(calls) == 4 and calls[-1].count(' -e src/') == 6   # slycot: its own step
    # set up already: straight to the run
    again = demo(venv)
    assert again.returncode == 0 and again.stderr == ''


def test_a_failed_step_names_itself_and_shows_the_logs_tail(tmp_path):
    venv = stub_venv(tmp_path)
    r = demo(venv, STUB_PIP_FAIL='1')
    assert r.returncode == 1
    assert 'FIRST RUN STARTS' not in r.stdout
    assert 'dev.sh: failed: installing the six packages' in r.stderr
    assert 'ERROR: stub failure' in r.stderr
    assert len(r.stderr.splitlines()) <= 30
    assert not (venv / '.halfcar-installed').exists()
