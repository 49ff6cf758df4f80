"""``halfcar --version`` and argcomplete tab completion (the protocol bash's hook speaks)."""

import os
import subprocess
import sys

import pytest

HALFCAR = [sys.executable, '-m', 'halfcar_bringup.cli.main']


def test_version_is_the_installed_one():
    from importlib.metadata import version

    r = subprocess.run([*HALFCAR, '--version'], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0
    assert r.stdout.strip() == f'halfcar {version("halfcar_bringup")}'


def subcommands(prefix: str) -> list[str]:
    import argparse

    from halfcar_bringup.cli.main import build_parser

    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return sorted(c for c in sub.choices if c.startswith(prefix))


@pytest.mark.parametrize('line, expected', [
    ('halfcar r', None),
    ('halfcar replay bag --controller mf', ['mfaflc']),
])
def test_tab_completion(tmp_path, line, expected):
    pytest.importorskip('argcomplete')
    out = tmp_path / 'completions'
    env = {**os.environ, '_ARGCOMPLETE': '1', 'COMP_LINE': line, 'COMP_POINT': str(len(line)),
           '_ARGCOMPLETE_IFS': '\v', '_ARGCOMPLETE_STDOUT_FILENAME': str(out)}
    r = subprocess.run(HALFCAR, capture_output=True, text=True, timeout=60, env=env)
    assert r.returncode == 0, r.stderr
    got = sorted(w.strip() for w in out.read_text().split('\v'))
    assert got == (expected or subcommands('r'))
