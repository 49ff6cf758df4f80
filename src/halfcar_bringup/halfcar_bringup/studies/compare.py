"""``halfcar compare``: every controller on every road, with tables and figures."""

from __future__ import annotations

import csv
import multiprocessing as mp
import multiprocessing.connection as mp_connection
import os
import signal
import sys
import warnings
from pathlib import Path
from typing import Any, Sequence

from halfcar_plant.model import VehicleParams

from halfcar_bringup.run.spec import RunSpec

PAPER_SINE_PITCH = {'passive': 1.7193, 'pid': 1.4373, 'ipid': 0.862, 'mfaflc': 0.5478}
"""Section 4.2, "maximum values of body angular acceleration": peak pitch rate [deg/s] (SPEC 8)."""

PAPER_SINE_HEAVE_REDUCTION = {'passive': 61.1, 'pid': 54.23, 'ipid': 33.15}
"""Section 4.2: MFAFLC's reduction of the peak vertical body acceleration against each [%]."""

COLUMNS = [
    ('heave_acc_peak_mps2', 'peak z̈c [m/s²]'),
    ('heave_acc_rms_mps2', 'RMS z̈c [m/s²]'),
    ('pitch_acc_peak_radps2', 'peak θ̈ [rad/s²]'),
    ('pitch_acc_rms_radps2', 'RMS θ̈ [rad/s²]'),
    ('pitch_rate_peak_degps', 'peak θ̇ [deg/s]'),
    ('heave_acc_wk_rms_mps2', 'Wk RMS z̈c [m/s²]'),
    ('deflection_ratio_front', 'defl/limit F'),
    ('deflection_ratio_rear', 'defl/limit R'),
    ('tyre_load_ratio_front', 'Fdyn/Fstat F'),
    ('tyre_load_ratio_rear', 'Fdyn/Fstat R'),
    ('force_ratio', 'peak u/umax'),
    ('force_saturated_share', 'saturated'),
]


class StudyStopped(Exception):
    """A signal ended the study; the finished runs' bags are complete, nothing else is written."""


class StudyFailed(RuntimeError):
    """Some runs failed (one line saying which and why); the others' tables are written."""


def _one(spec: RunSpec, out: Path, should_stop=None, force: bool = False):
    from halfcar_bringup.run.runner import record_run
    from halfcar_bringup.run.outcome import run_failure

    bag = out / f'{spec.controller}_{spec.road}'
    metrics, stats = record_run(spec, bag, quiet=True, should_stop=should_stop, force=force)
    return metrics, stats.interrupted, run_failure(stats, metrics)


_STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


def _die_with_parent() -> None:
    """Ask Linux to send this process SIGTERM when its parent dies (no-op elsewhere)."""
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def _worker(spec: RunSpec, out: Path, parent: int, conn, force: bool = False) -> None:
    """One run in a child process: a signal (or the parent's death) closes its bag early."""
    stop = {'set': False}

    def handle(signum, frame):
        stop['set'] = True

    for sig in _STOP_SIGNALS:
        signal.signal(sig, handle)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, _STOP_SIGNALS)  # blocked by the parent at fork
    _die_with_parent()
    if os.getppid() != parent:
        return
    try:
        conn.send(('done', *_one(spec, out, should_stop=lambda: stop['set'], force=force)))
    except BaseException as err:  # reported by the parent as one line
        try:
            conn.send(('error', f'{type(err).__name__}: {" ".join(str(err).split())[:300]}'))
        except OSError:
            pass
    finally:
        conn.close()


def _run_all(specs: Sequence[RunSpec], out: Path, jobs: int, should_stop, force: bool = False):
    """Yield ``(spec, kind, payload)`` per run, `jobs` child processes at a time.

    A stop request sends SIGTERM to the running children (each closes its bag
    and reports back) and starts no more; with ``jobs == 1`` runs stay in process.
    """
    stopped = should_stop if should_stop is not None else (lambda: False)
    if jobs == 1:
        for spec in specs:
            if stopped():
                return
            yield spec, 'done', _one(spec, out, should_stop=stopped, force=force)
        return
    ctx = mp.get_context('fork')
    pending = list(specs)
    running: dict[Any, tuple[Any, RunSpec]] = {}
    stopping = False
    sys.stdout.flush()
    sys.stderr.flush()
    try:
        while pending or running:
            if not stopping and stopped():
                stopping = True
                pending.clear()
                for proc, _ in running.values():
                    proc.terminate()
            while pending and len(running) < jobs:
                spec = pending.pop(0)
                recv, send = ctx.Pipe(duplex=False)
                proc = ctx.Process(target=_worker, args=(spec, out, os.getpid(), send, force),
                                   daemon=True)
                mask = signal.pthread_sigmask(signal.SIG_BLOCK, _STOP_SIGNALS)
                try:  # a signal now waits for the child's own handlers
                    with warnings.catch_warnings():  # 3.12 counts numpy's idle BLAS threads
                        warnings.filterwarnings('ignore', 'This process .* is multi-threaded',
                                                DeprecationWarning)
                        proc.start()
                finally:
                    signal.pthread_sigmask(signal.SIG_SETMASK, mask)
                send.close()
                running[recv] = (proc, spec)
            for conn in mp_connection.wait(list(running), timeout=0.2):
                proc, spec = running.pop(conn)
                try:
                    kind, *payload = conn.recv()
                except (EOFError, OSError):
                    kind, payload = 'error', [None]
                conn.close()
                proc.join()
                if kind == 'error' and payload[0] is None:
                    payload = [f'the worker ended with status {proc.exitcode}']
                yield spec, kind, payload[0] if kind == 'error' else tuple(payload)
    finally:
        for proc, _ in running.values():
            proc.terminate()
        for proc, _ in running.values():
            proc.join(5.0)


def run_comparison(specs: Sequence[RunSpec], out: Path, jobs: int = 2, should_stop=None,
                   figures: bool = True, force: bool = False, command: str = '',
                   progress=None) -> Path:
    """Run `specs` in `jobs` processes; write bags, metrics.md, metrics.csv, figures and
    report.html to `out`. `progress(done, total, note)` hears of each finished run.

    Raises
    ------
    StudyStopped
        When `should_stop` turned true: no tables or figures are written.
    StudyFailed
        After writing the tables of the runs that succeeded, when some failed.
    """
    from halfcar_bags.reader import read_bag
    from halfcar_bringup.run.progress import Counter

    out.mkdir(parents=True, exist_ok=True)
    results: dict[tuple[str, str], tuple[dict[str, Any], Any]] = {}
    failures: list[str] = []
    interrupted = False
    progress = progress or Counter('compare', len(specs))
    for spec, kind, payload in _run_all(specs, out, jobs, should_stop, force):
        name = f'{spec.controller} on {spec.road}'
        if kind == 'error':
            failures.append(f'{name}: {payload}')
            continue
        metrics, stopped, failure = payload
        if failure:
            failures.append(f'{name}: {failure}')
        elif stopped:
            interrupted = True
        else:
            bag = out / f'{spec.controller}_{spec.road}'
            results[(spec.road, spec.controller)] = (metrics, read_bag(bag))
            progress(len(results), len(specs), f'done: {name}')
    if interrupted or (should_stop is not None and should_stop()):
        raise StudyStopped(f'{len(results)} of {len(specs)} runs finished; their bags and those '
                           f'of the runs cut short are closed and readable in {out}; no tables '
                           'or figures written')
    if results:
        write_csv(results, out / 'metrics.csv')
        md = markdown(results)
        ablation = None
        if {'sine', 'bump', 'random'} <= {r for r, _ in results} and \
                {'mfaflc', 'ipid'} <= {c for _, c in results}:   # the full comparison
            ablation = ablation_rows(specs[0].plant)
            md += '\n' + ablation_markdown(*ablation)
        (out / 'metrics.md').write_text(md)
    written = []
    if figures and results:
        from halfcar_bringup.report.figures import road_figures

        vehicle = VehicleParams.from_parameters(specs[0].plant)
        for road in dict.fromkeys(r for r, _ in results):
            runs = {c: run for (r, c), (_, run) in results.items() if r == road}
            written += road_figures(runs, road, vehicle, out / 'figures')
    if results:
        from halfcar_bringup.report.html import Table, comparison_report

        extra = [] if ablation is None else [Table(ABLATION_CAPTION, ablation[0], ablation[1],
                                                   note=ablation[2])]
        comparison_report(out, results, written, command, specs, extra=extra)
    if failures:
        done = f'tables written for the other {len(results)}' if results else 'no tables'
        raise StudyFailed(f'{len(failures)} of {len(specs)} runs failed ({done}): '
                          + '; '.join(failures))
    return out


def write_csv(results, path: Path) -> None:
    """Long format: road, controller, metric, value."""
    with path.open('w', newline='') as f:
        w = csv.writer(f)
        w.writerow(['road', 'controller', 'metric', 'value'])
        for (road, ctrl), (metrics, _) in results.items():
            for k, v in metrics.items():
                w.writerow([road, ctrl, k, v])


def _fmt(v) -> str:
    if v is None:
        return '–'
    if isinstance(v, float):
        return f'{v:.4g}'
    return str(v)


def _reduction(ours: float, other: float) -> float:
    return 100.0 * (other - ours) / other if other else float('nan')


EXTRA_KEYS = ('settling_time_s', 'heave_acc_fft_peak_mps2', 'pitch_acc_fft_peak_radps2')
"""Per-road metrics shown in a table of their own when present (bump settling, random spectra)."""


def road_tables(results):
    """What metrics.md and report.html tabulate per road, from the metrics present.

    Yields ``(road, {controller: metrics}, windows, extra)``: `windows` lists
    ``(prefix, caption, [(key, header), ...])`` for the whole run and the steady state,
    `extra` the `EXTRA_KEYS` present.
    """
    for road in dict.fromkeys(r for r, _ in results):
        rows = {c: m for (r, c), (m, _) in results.items() if r == road}
        windows = []
        for prefix, caption in (('', 'whole run'), ('ss_', 'steady state')):
            cols = [(prefix + k, h) for k, h in COLUMNS
                    if any(prefix + k in m for m in rows.values())]
            if cols:
                windows.append((prefix, caption, cols))
        extra = [k for k in EXTRA_KEYS if any(k in m for m in rows.values())]
        yield road, rows, windows, extra


def markdown(results) -> str:
    """The comparison as Markdown: one table per road, then the paper's headline numbers."""
    lines = ['# Controller comparison', '',
             'Nominal car (M = 500 kg, m_t = 30 kg), presets of SPEC §4. '
             'Metric definitions: docs/metrics.md. Lower is better everywhere.', '']
    for road, rows, windows, extra in road_tables(results):
        for _, caption, cols in windows:
            lines += [f'## {road} road — {caption}', '',
                      '| controller | ' + ' | '.join(h for _, h in cols) + ' |',
                      '|---|' + '---|' * len(cols)]
            for ctrl, m in rows.items():
                lines.append(f'| {ctrl} | ' + ' | '.join(_fmt(m.get(k)) for k, _ in cols) + ' |')
            lines.append('')
        if extra:
            lines += ['| controller | ' + ' | '.join(extra) + ' |', '|---|' + '---|' * len(extra)]
            for ctrl, m in rows.items():
                lines.append(f'| {ctrl} | ' + ' | '.join(_fmt(m.get(k)) for k in extra) + ' |')
            lines.append('')
    sine = {c: m for (r, c), (m, _) in results.items() if r == 'sine'}
    if sine:
        lines += ['## The paper\'s headline numbers (sine road, steady state t ≥ 5 s)', '',
                  '| quantity | paper | ours |', '|---|---|---|']
        for ctrl, paper in PAPER_SINE_PITCH.items():
            ours = sine.get(ctrl, {}).get('ss_pitch_rate_peak_degps')
            lines.append(f'| peak pitch rate, {ctrl} [deg/s] | {paper} | {_fmt(ours)} |')
        for ctrl in PAPER_SINE_PITCH:
            ours = sine.get(ctrl, {}).get('ss_pitch_acc_peak_radps2')
            lines.append(f'| peak pitch acceleration, {ctrl} [rad/s²] | – (the paper\'s '
                         f'"angular acceleration" reads as pitch rate, SPEC §8) | {_fmt(ours)} |')
        mf = sine.get('mfaflc', {}).get('ss_heave_acc_peak_mps2')
        for ctrl, paper in PAPER_SINE_HEAVE_REDUCTION.items():
            other = sine.get(ctrl, {}).get('ss_heave_acc_peak_mps2')
            ours = None if mf is None or other is None else _reduction(mf, other)
            lines.append(f'| MFAFLC peak z̈c reduction vs {ctrl} [%] | {paper} | {_fmt(ours)} |')
        lines.append('')
    return '\n'.join(lines)


ABLATION = (
    ('MFAFLC', 'mfaflc', {}),
    ('MFAFLC without the fuzzy part (gamma = 0)', 'mfaflc', {'gamma': 0.0}),
    ('MFAFLC without the fractional term (k = 0)', 'mfaflc', {'fo_gain': 0.0}),
    ('iPID at MFAFLC\'s ESO bandwidth', 'ipid', 'same_eso'),
    ('iPID, paper-calibrated', 'ipid', {}),
)
"""Rows of the ablation table: label, controller, controller_params ('same_eso': MFAFLC's w0)."""


def ablation_rows(plant=None):
    """What each part of MFAFLC buys: ``(header, rows, note)`` of the ablation on three roads.

    Metrics only (no bags, `runner.record_run` into an accumulator); every observer-based
    row uses MFAFLC's ESO unless its label says otherwise.
    """
    from halfcar_controller import registry

    from halfcar_bringup.run.runner import record_run

    plant = dict(plant or {})
    w0 = next(p.default for p in registry.get('mfaflc').parameters if p.name == 'eso_bandwidth')
    cols = (('sine', 'ss_pitch_rate_peak_degps', 'sine: ss peak θ̇ [deg/s]'),
            ('bump', 'heave_acc_rms_mps2', 'bump: RMS z̈c [m/s²]'),
            ('bump', 'settling_time_s', 'bump: settling [s]'),
            ('random', 'heave_acc_rms_mps2', 'random: RMS z̈c [m/s²]'),
            ('random', 'pitch_acc_rms_radps2', 'random: RMS θ̈ [rad/s²]'),
            ('random', 'tyre_load_ratio', 'random: Fdyn/Fstat'))
    note = (f'Nominal car; every ESO at ω0 = {w0:g} rad/s unless the row says otherwise '
            '(the paper-calibrated iPID keeps its own). Random road: seed 1.')
    rows = []
    for label, ctrl, params in ABLATION:
        params = {'eso_bandwidth': w0} if params == 'same_eso' else params
        ms = {}
        for road in ('sine', 'bump', 'random'):
            spec = RunSpec(ctrl, road, plant=plant, controller_params=dict(params))
            ms[road], _ = record_run(spec, None, quiet=True)
            ms[road]['tyre_load_ratio'] = max(ms[road]['tyre_load_ratio_front'],
                                              ms[road]['tyre_load_ratio_rear'])
        rows.append([label] + [_fmt(ms[r].get(k)) for r, k, _ in cols])
    return ['variant'] + [h for _, _, h in cols], rows, note


ABLATION_CAPTION = 'Ablation: what each part of MFAFLC buys'


def ablation_markdown(header, rows, note) -> str:
    """The ablation of `ablation_rows` as a Markdown section."""
    lines = [f'## {ABLATION_CAPTION}', '', note, '',
             '| ' + ' | '.join(header) + ' |', '|---|' + '---|' * (len(header) - 1)]
    lines += ['| ' + ' | '.join(r) + ' |' for r in rows]
    return '\n'.join(lines) + '\n'


def ablation_table(plant=None) -> str:
    """The ablation as Markdown (what ``halfcar compare`` appends to metrics.md)."""
    return ablation_markdown(*ablation_rows(plant))
