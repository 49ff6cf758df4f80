"""Progress: a bar that moves on a terminal (seen through a pseudo-terminal), plain lines without
control codes otherwise."""

import io
import os
import pty
import re
import select
import subprocess
import sys
import time

import numpy as np

from halfcar_bringup.run.progress import Counter, Progress, RunProgress, is_terminal
from halfcar_plant.rundata import RunData

HALFCAR = [sys.executable, '-m', 'halfcar_bringup.cli.main']
CONTROL = re.compile(r'[\r\x1b\x08]')


def run_on_pty(args, timeout=120):
    """Run with stderr on a pseudo-terminal; returns (exit status, what the terminal showed)."""
    master, slave = pty.openpty()
    env = {**os.environ, 'TERM': 'xterm', 'COLUMNS': '100'}
    proc = subprocess.Popen(args, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                            stderr=slave, env=env)
    os.close(slave)
    chunks = []
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        ready, _, _ = select.select([master], [], [], 1.0)
        if ready:
            try:
                data = os.read(master, 65536)
            except OSError:  # EIO: the child closed the terminal
                break
            if not data:
                break
            chunks.append(data)
        elif proc.poll() is not None:
            break
    os.close(master)
    return proc.wait(timeout=30), b''.join(chunks).decode('utf-8', 'replace')


def test_a_terminal_sees_the_run_progress_bar_move(tmp_path):
    rc, screen = run_on_pty([*HALFCAR, 'run', '--controller', 'passive', '--road', 'sine',
                             '--duration', '6', '--out', str(tmp_path)])
    assert rc == 0, screen
    frames = [f for f in screen.split('\r') if '%|' in f]
    shares = [int(m.group(1)) for f in frames if (m := re.search(r'(\d+)%\|', f))]
    assert len(set(shares)) >= 3, screen
    assert shares == sorted(shares), shares
    assert shares[-1] == 100
    assert 'passive_sine' in frames[-1] and '6/6s' in frames[-1]


def test_a_non_terminal_run_prints_no_control_codes(tmp_path):
    r = subprocess.run([*HALFCAR, 'run', '--controller', 'passive', '--road', 'sine',
                        '--duration', '6', '--out', str(tmp_path)], capture_output=True,
                       text=True, timeout=120, env={**os.environ, 'TERM': 'xterm'})
    assert r.returncode == 0, r.stderr
    assert not CONTROL.search(r.stderr + r.stdout), repr(r.stderr[:200])
    for line in r.stderr.splitlines():
        assert re.fullmatch(r'passive_sine: +\d+ % \([\d.]+/6 s\)', line), line


def block(t0, n, dt=1e-3):
    t = t0 + dt * np.arange(n)
    z2 = np.zeros((n, 2))
    return RunData(t, z2, z2, np.zeros(n), np.zeros(n), z2, z2, z2, z2, z2, z2, z2,
                   np.zeros((n, 4)), np.zeros((n, 4)), z2)


def test_plain_lines_are_periodic_whole_lines():
    out = io.StringIO()
    p = RunProgress(2.0, 'run', stream=out, period=0.0)
    for k in range(4):
        p.write_block(block(0.5 * k, 500))
    p.close()
    lines = out.getvalue().splitlines()
    assert lines == ['run:  25 % (0.5/2 s)', 'run:  50 % (1/2 s)', 'run:  75 % (1.5/2 s)',
                     'run: 100 % (2/2 s)']
    quiet = io.StringIO()
    p = RunProgress(2.0, 'run', stream=quiet, period=60.0)
    p.write_block(block(0.0, 2000))
    assert quiet.getvalue() == ''  # work shorter than a period prints nothing


class FakeTerminal(io.StringIO):
    def isatty(self):
        return True


def test_counter_on_a_terminal_redraws_and_elsewhere_prints_each_run(monkeypatch):
    monkeypatch.setenv('TERM', 'xterm')
    tty = FakeTerminal()
    assert is_terminal(tty) and not is_terminal(io.StringIO())
    c = Counter('compare', 3, stream=tty)
    for k in range(1, 4):
        c(k, 3, f'done: run {k}')
    text = tty.getvalue()
    assert '\r' in text and '3/3' in text and 'done: run 3' in text
    log = io.StringIO()
    c = Counter('compare', 3, stream=log)
    for k in range(1, 4):
        c(k, 3, f'done: run {k}')
    assert log.getvalue().splitlines() == [f'compare: {k}/3: done: run {k}' for k in (1, 2, 3)]
    monkeypatch.setenv('TERM', 'dumb')
    assert not is_terminal(tty)


def test_progress_total_zero_is_complete():
    out = io.StringIO()
    p = Progress(0, 'empty', stream=out, period=0.0)
    p.update_to(0)
    assert out.getvalue() == 'empty: 100 % (0/0)\n'
