"""report.html of compare and sweep: self-contained, from the same data as the Markdown, and
rendered by headless Debian Chromium (Chrome DevTools protocol) without a console error, with
every image decoded and a screenshot that is not blank."""

import base64
import io
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time

import pytest

from halfcar_bringup.report import html as report
from halfcar_bringup.run.spec import RunSpec
from halfcar_bringup.studies.compare import run_comparison

CHROMIUM_FLAGS = ['--headless', '--no-sandbox', '--disable-gpu', '--disable-quic',
                  '--no-first-run', '--disable-background-networking',
                  '--disable-component-update', '--disable-sync']


@pytest.fixture(scope='module')
def comparison(tmp_path_factory):
    out = tmp_path_factory.mktemp('compare')
    specs = [RunSpec.from_sources(c, 'sine', 5.5) for c in ('passive', 'mfaflc')]
    run_comparison(specs, out, jobs=1, command='halfcar compare --roads sine',
                   progress=lambda *a: None)
    return out


@pytest.fixture(scope='module')
def sweep(tmp_path_factory):
    from halfcar_bringup.report.sweep_figures import write_figures

    out = tmp_path_factory.mktemp('sweep')
    rows = []
    for i, (ctrl, m) in enumerate([(c, m) for c in ('pid', 'mfaflc') for m in (450, 500, 550)]):
        rows.append({'controller': ctrl, 'road': 'random', 'seed': '1', 'status': 'ok',
                     'plant_node.sprung_mass': str(m), 'heave_acc_rms_mps2': str(0.1 + 0.01 * i),
                     'force_ratio': str(0.2 + 0.05 * i)})
    rows[-1]['status'] = 'failed: test'
    figures = write_figures(rows, out / 'figures')
    report.sweep_report(out, rows, figures, 'Sweep: pid, mfaflc on the random road',
                        'halfcar sweep --controllers pid mfaflc --road random')
    return out, rows, figures


@pytest.fixture(scope='module')
def suite(tmp_path_factory):
    """A small ``halfcar suite`` through the CLI: two families' worth of short cases."""
    out = tmp_path_factory.mktemp('suite')
    cases = ['paper_bump', 'pothole', 'fr_heave_0.960hz', 'fr_heave_9.189hz', 'fr_pitch_1.067hz',
             'fr_pitch_9.189hz', 'fr_heave_3.008hz', 'fr_pitch_3.303hz']
    proc = subprocess.run([sys.executable, '-m', 'halfcar_bringup.cli', 'suite', '--controllers',
                           'pid', 'mfaflc', *[a for c in cases for a in ('--case', c)],
                           '--out', str(out), '--quiet'], capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr
    return out


def test_suite_report_has_the_leaderboard_and_the_frequency_responses(suite):
    page = (suite / 'report.html').read_text(encoding='utf-8')
    assert 'Leaderboard: paper' in page and 'Leaderboard: shapes' in page
    assert 'Leaderboard: frequency' not in page          # drawn, not ranked
    assert 'frequency response' in page and 'leaderboard' in page   # the two figures' captions
    assert page.count('<img ') == 2
    assert 'halfcar-suite-v1@' in page


def test_comparison_report_is_self_contained_with_the_papers_values(comparison):
    page = (comparison / 'report.html').read_text(encoding='utf-8')
    refs = re.findall(r'(?:src|href)="([^"]*)"', page)
    assert refs and all(r.startswith(('data:', '#')) for r in refs), refs
    assert '<script' not in page
    pngs = sorted((comparison / 'figures').glob('*.png'))
    imgs = re.findall(r'<img [^>]*src="data:image/png;base64,([^"]+)"', page)
    assert len(pngs) == 6 and len(imgs) == len(pngs)
    assert sorted(base64.b64decode(i) for i in imgs) == sorted(p.read_bytes() for p in pngs)
    assert 'halfcar compare --roads sine' in page
    assert 'halfcar run --controller mfaflc --road sine' in page
    # the paper's value and ours on one row
    metrics = {r['controller']: r for r in _csv(comparison / 'metrics.csv')}
    ours = float(metrics['passive']['ss_pitch_rate_peak_degps'])
    row = re.search(r'<tr><td>peak pitch rate θ̇, passive \[deg/s\]</td>(.*?)</tr>', page)
    assert row, 'no paper row for passive'
    cells = re.findall(r'<td[^>]*>([^<]*)</td>', row.group(1))
    assert cells[0] == '1.7193' and cells[1] == f'{ours:.4g}'


def _csv(path):
    import csv

    by = {}
    with path.open(newline='') as f:
        for r in csv.DictReader(f):
            by.setdefault(r['controller'], {'controller': r['controller']})[r['metric']] = \
                r['value']
    return list(by.values())


def test_every_metrics_md_number_is_in_the_report(comparison):
    md = (comparison / 'metrics.md').read_text(encoding='utf-8')
    page = (comparison / 'report.html').read_text(encoding='utf-8')
    cells = {c.strip() for line in md.splitlines() if line.startswith('| ')
             for c in line.strip('|').split('|')}
    numbers = {c for c in cells if re.fullmatch(r'-?[0-9.e+-]+', c)}
    assert len(numbers) > 30
    html_cells = set(re.findall(r'<td[^>]*>([^<]*)</td>', page))
    assert numbers <= html_cells, sorted(numbers - html_cells)[:10]


def test_sweep_report_has_its_tables_and_figures(sweep):
    out, rows, figures = sweep
    page = (out / 'report.html').read_text(encoding='utf-8')
    assert page.count('<img ') == len(figures) > 0
    assert '<td>mfaflc</td><td>3</td><td>0</td><td>0</td><td>1</td>' in page
    assert 'halfcar sweep --controllers pid mfaflc --road random' in page


# -- in a real browser ---------------------------------------------------------------------------

def chromium_or_skip() -> str:
    exe = shutil.which('chromium') or shutil.which('chromium-browser')
    if exe is None:
        if os.environ.get('CI') == 'true':
            pytest.fail('chromium is not installed: .ci/run must install it (apt-get install '
                        'chromium)')
        pytest.skip('chromium is not installed (apt-get install -y chromium); CI installs it')
    return exe


class DevTools:
    """A minimal Chrome DevTools protocol client over one flat browser session."""

    def __init__(self, url: str):
        from websockets.sync.client import connect

        self.ws = connect(url, max_size=None, open_timeout=30).__enter__()
        self.next_id = 0
        self.events: list[dict] = []

    def call(self, method: str, session: str | None = None, timeout: float = 60, **params):
        self.next_id += 1
        msg = {'id': self.next_id, 'method': method, 'params': params}
        if session:
            msg['sessionId'] = session
        self.ws.send(json.dumps(msg))
        deadline = time.monotonic() + timeout
        while True:
            reply = json.loads(self.ws.recv(timeout=max(deadline - time.monotonic(), 0.1)))
            if reply.get('id') == self.next_id:
                if 'error' in reply:
                    raise AssertionError(f'{method}: {reply["error"]}')
                return reply.get('result', {})
            self.events.append(reply)

    def wait_event(self, name: str, timeout: float = 60) -> dict:
        deadline = time.monotonic() + timeout
        while True:
            for i, e in enumerate(self.events):
                if e.get('method') == name:
                    return self.events.pop(i)
            self.events.append(json.loads(self.ws.recv(
                timeout=max(deadline - time.monotonic(), 0.1))))

    def errors(self) -> list[str]:
        found = []
        for e in self.events:
            m, p = e.get('method'), e.get('params', {})
            if m == 'Runtime.consoleAPICalled' and p.get('type') in ('error', 'assert'):
                found.append('console: ' + ' '.join(str(a.get('value', a.get('description')))
                                                    for a in p.get('args', [])))
            elif m == 'Runtime.exceptionThrown':
                found.append('exception: ' + p['exceptionDetails'].get('text', ''))
            elif m == 'Log.entryAdded' and p['entry'].get('level') == 'error':
                found.append('log: ' + p['entry'].get('text', ''))
        return found


def test_without_chromium_ci_fails_and_elsewhere_skips(monkeypatch):
    monkeypatch.setattr(shutil, 'which', lambda name: None)
    monkeypatch.setenv('CI', 'true')
    with pytest.raises(pytest.fail.Exception, match='chromium is not installed'):
        chromium_or_skip()
    monkeypatch.delenv('CI')
    with pytest.raises(pytest.skip.Exception, match='CI installs it'):
        chromium_or_skip()


@pytest.fixture(scope='module')
def browser():
    exe = chromium_or_skip()
    with tempfile.TemporaryDirectory(prefix='halfcar-chromium-') as profile:
        proc = subprocess.Popen([exe, *CHROMIUM_FLAGS, f'--user-data-dir={profile}',
                                 '--remote-debugging-address=127.0.0.1',
                                 '--remote-debugging-port=0', 'about:blank'],
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                                start_new_session=True)
        try:
            url = None
            deadline = time.monotonic() + 60
            while url is None and time.monotonic() < deadline:
                line = proc.stderr.readline()
                if not line:
                    break
                m = re.search(r'DevTools listening on (ws://127\.0\.0\.1:\d+/\S+)', line)
                url = m.group(1) if m else None
            assert url, 'chromium did not start its DevTools endpoint'
            tools = DevTools(url)
            yield tools
            tools.ws.close()
        finally:
            _stop_group(proc)


def _stop_group(proc: subprocess.Popen) -> None:
    """End chromium and every helper process it started, before its profile is removed (a
    renderer left running writes into the profile while it is being deleted)."""
    for sig, wait in ((signal.SIGTERM, 20.0), (signal.SIGKILL, 10.0)):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            break
        deadline = time.monotonic() + wait
        while time.monotonic() < deadline:
            proc.poll()
            try:
                os.killpg(proc.pid, 0)
            except ProcessLookupError:
                return
            time.sleep(0.05)


def render(tools: DevTools, url: str, width=1280, height=1400):
    """Load `url` in a new tab: (errors, [naturalWidth of each image], screenshot PNG)."""
    target = tools.call('Target.createTarget', url='about:blank')['targetId']
    session = tools.call('Target.attachToTarget', targetId=target, flatten=True)['sessionId']
    for domain in ('Runtime', 'Log', 'Page'):
        tools.call(f'{domain}.enable', session)
    tools.call('Emulation.setDeviceMetricsOverride', session, width=width, height=height,
               deviceScaleFactor=1, mobile=False)
    tools.events.clear()
    tools.call('Page.navigate', session, url=url)
    tools.wait_event('Page.loadEventFired')
    widths = tools.call('Runtime.evaluate', session, awaitPromise=True, returnByValue=True,
                        expression='Promise.all(Array.from(document.images).map('
                                   'i => i.decode().then(() => i.naturalWidth, () => 0)))'
                        )['result']['value']
    shot = base64.b64decode(tools.call('Page.captureScreenshot', session, format='png')['data'])
    time.sleep(0.2)  # late console messages
    tools.call('Runtime.evaluate', session, expression='1')
    errors = tools.errors()
    tools.call('Target.closeTarget', targetId=target)
    return errors, widths, shot


def not_blank(png: bytes) -> tuple[float, int]:
    """(share of non-white pixels, distinct colours) of a screenshot."""
    import numpy as np
    from PIL import Image

    img = np.asarray(Image.open(io.BytesIO(png)).convert('RGB')).astype(np.uint32)
    ink = float(np.mean(np.any(img < 235, axis=2)))
    colours = len(np.unique((img[..., 0] << 16) | (img[..., 1] << 8) | img[..., 2]))
    return ink, colours


def test_harness_sees_a_console_error_and_a_broken_image(browser, tmp_path):
    bad = tmp_path / 'bad.html'
    bad.write_text('<!DOCTYPE html><html><head><link rel="icon" href="data:,"></head><body>'
                   '<img src="data:image/png;base64,AAAA"><script>console.error("boom")'
                   '</script></body></html>')
    errors, widths, _ = render(browser, bad.as_uri())
    assert widths == [0]
    assert any('boom' in e for e in errors), errors


@pytest.mark.parametrize('which', ['compare', 'sweep', 'suite'])
def test_report_renders_in_headless_chromium(browser, comparison, sweep, suite, which):
    out = {'compare': comparison, 'sweep': sweep[0], 'suite': suite}[which]
    page = out / 'report.html'
    errors, widths, shot = render(browser, page.as_uri())
    assert errors == []
    n = (page.read_text(encoding='utf-8')).count('<img ')
    assert len(widths) == n > 0 and all(w > 0 for w in widths), widths
    (out / 'screenshot.png').write_bytes(shot)
    ink, colours = not_blank(shot)
    assert ink > 0.03 and colours > 64, (ink, colours)
