"""One run, end to end, for every command: record it, or measure it without a bag."""

from __future__ import annotations

from pathlib import Path

from halfcar_plant.model import VehicleParams

from .scenarios import RunSpec, simulate


def run_metrics(spec: RunSpec, bag: Path | None = None):
    """Run `spec` without ROS; returns (metrics, stats). With `bag`, also record it there."""
    if bag is not None:
        from .cli import record_run

        return record_run(spec, bag, quiet=True)
    from .metrics import compute_metrics

    data, stats = simulate(spec)
    vehicle = VehicleParams.from_parameters(spec.plant)
    metrics = compute_metrics(data, vehicle, steady_state_from=spec.scenario().steady_state_from,
                              bump=spec.road == 'bump')
    return metrics, stats
