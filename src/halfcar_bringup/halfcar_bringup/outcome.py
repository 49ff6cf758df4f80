"""How a run ended, in the terms the command line reports: failed, interrupted or done.

Exit statuses (docs/cli.md): 0 done, 1 a failed run, 2 bad input, 128 + the
signal number for a run ended by a signal (130 SIGINT, 143 SIGTERM).
"""

from __future__ import annotations

import math
from typing import Any

EXIT_FAILED = 1
EXIT_BAD_INPUT = 2

VITAL_METRICS = ('heave_acc_rms_mps2', 'pitch_acc_rms_radps2', 'pitch_rate_peak_degps',
                 'deflection_peak_m_front', 'deflection_peak_m_rear',
                 'tyre_load_ratio_front', 'tyre_load_ratio_rear')
"""Metrics that are finite exactly when every recorded sample of their signal is."""


def run_failure(stats, metrics: dict[str, Any] | None) -> str | None:
    """One line saying why a finished run failed, or None.

    The graph's own `GraphStats.nonfinite` when it has one; else a non-finite
    vital metric, which only a non-finite sample can cause.
    """
    reason = getattr(stats, 'nonfinite', None)
    if reason:
        return str(reason)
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


def signal_status(signum: int) -> int:
    """Exit status of a process ended by signal `signum`, as a shell reports it."""
    return 128 + int(signum)
