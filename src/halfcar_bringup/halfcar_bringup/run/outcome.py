"""How a run ended, in the terms the command line reports: failed, interrupted or done.

Exit statuses (docs/cli.md): 0 done, 1 a failed run, 2 bad input, 128 + the
signal number for a run ended by a signal (130 SIGINT, 143 SIGTERM; the flag
that catches the signal is `halfcar_plant.stop.StopFlag`).
"""

from __future__ import annotations

import json
import math
import os
import sys
from pathlib import Path
from typing import Any

from halfcar_plant.stop import StopFlag

EXIT_FAILED = 1
EXIT_BAD_INPUT = 2

VITAL_METRICS = ('heave_acc_rms_mps2', 'pitch_acc_rms_radps2', 'pitch_rate_peak_degps',
                 'deflection_peak_m_front', 'deflection_peak_m_rear',
                 'tyre_load_ratio_front', 'tyre_load_ratio_rear')
"""Metrics that are finite exactly when every recorded sample of their signal is."""


def run_failure(stats, metrics: dict[str, Any] | None) -> str | None:
    """One line saying why a finished run failed, or None.

    The graph's own `GraphStats.nonfinite` when it has one; else a non-finite
    vital metric, which only a non-finite sample can cause (a run stopped before its first
    sample has no samples to judge: its metrics are NaN, and it did not fail).
    """
    reason = getattr(stats, 'nonfinite', None)
    if reason:
        return f'the run went non-finite: {reason}'
    if getattr(stats, 'interrupted', False) and getattr(stats, 'steps', 1) == 0:
        return None
    bad = [k for k in VITAL_METRICS
           if isinstance((metrics or {}).get(k), float) and not math.isfinite(metrics[k])]
    if bad:
        return f'non-finite samples in the run ({", ".join(bad)} = {metrics[bad[0]]})'
    return None


def json_safe(value: Any) -> Any:
    """`value` with every non-finite float replaced by None (JSON has no NaN)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    return value


class RunFailed(Exception):
    """A run that could not finish (non-finite state, disk full): one line, exit status 1."""


def format_metrics(metrics: dict[str, Any]) -> str:
    """One ``name  value`` line per metric."""
    width = max(len(k) for k in metrics)
    lines = []
    for k, v in metrics.items():
        text = f'{v:.6g}' if isinstance(v, float) else str(v)
        lines.append(f'{k:<{width}}  {text}')
    return '\n'.join(lines)


def print_metrics(metrics: dict[str, Any], as_json: bool) -> None:
    """The metrics on stdout: aligned lines, or JSON with null for non-finite values."""
    if as_json:
        print(json.dumps(json_safe(metrics), indent=2, allow_nan=False))
    else:
        print(format_metrics(metrics))


def report_stats(stats, what: str) -> None:
    """Lines on stderr for what the plant's command gate had to do in a run."""
    if stats.rejected_commands:
        print(f'halfcar: note: {what}: the plant rejected {stats.rejected_commands} non-finite '
              'commands (the watchdog applied u = 0)', file=sys.stderr)
    trips = sum(1 for _, tripped in stats.watchdog_events if tripped)
    if trips:
        print(f'halfcar: note: {what}: the watchdog tripped {trips} times, first at '
              f't = {stats.watchdog_events[0][0]:.3f} s', file=sys.stderr)


def finish(stats, metrics, bag: Path | None, stop: StopFlag) -> int:
    """Exit status of a run (recorded to `bag`, or not); says on stderr why it failed or stopped."""
    failure = run_failure(stats, metrics)
    if failure:
        kept = f'; the bag {bag} keeps the samples recorded' if bag is not None else ''
        raise RunFailed(failure + kept)
    if stats.interrupted:
        closed = f'; the bag {bag} is closed and readable' if bag is not None else ''
        print(f'interrupted after {stats.steps} steps{closed}', file=sys.stderr)
        return stop.status or 130
    return 0


def usable_jobs() -> int:
    """Cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1
