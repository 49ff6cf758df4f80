"""The console entry (`cli.entry`): a quick exit after a run keeps its output and its status."""

from __future__ import annotations

import json
import subprocess
import sys

CLI = [sys.executable, '-m', 'halfcar_bringup.cli.main']


def test_quick_exit_flushes_the_whole_output_and_keeps_the_status(tmp_path):
    proc = subprocess.run(CLI + ['run', '--controller', 'pid', '--road', 'bump', '--duration',
                                 '0.5', '--no-bag', '--json', '--quiet'],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)['samples'] == 500
    bad = subprocess.run(CLI + ['metrics', str(tmp_path / 'none')], capture_output=True,
                         text=True, timeout=300)
    assert bad.returncode == 2
    assert bad.stderr.strip().endswith('no such bag')


def test_quick_exit_only_for_commands_that_leave_nothing_running():
    from halfcar_bringup.cli import main as cli

    assert 'compare' not in cli.QUICK_EXIT_COMMANDS and 'suite' not in cli.QUICK_EXIT_COMMANDS
    # a sweep's executor threads, figure child and files are done with when `main` returns
    # (tests/test_figure_child.py runs one to its end); a Dask client's threads, still alive,
    # keep the normal exit
    assert 'run' in cli.QUICK_EXIT_COMMANDS and 'sweep' in cli.QUICK_EXIT_COMMANDS
