"""Suite-wide switches.

``HALFCAR_REQUIRE_ROS=1`` (CI's ROS 2 leg) turns every skip of a ``ros``-marked test, and
every module skipped at collection, into a failure: there the rclpy tests must run. A test
that skips for another reason (e.g. root ignores a read-only directory) still skips.
"""

from __future__ import annotations

import os

import numpy as np
import pytest

REQUIRE_ROS = os.environ.get('HALFCAR_REQUIRE_ROS') == '1'


def _topic_rows(run) -> dict:
    """Per topic, the flat values of each step of `run` (a RunData), written out by hand
    from SPEC section 2 (not from bag_layout) as the bag tests' independent reference."""
    return {
        'road/profile': np.hstack([run.road, run.road_rate]),
        'body/accel': np.column_stack([run.heave_acc, run.pitch_acc]),
        'body/corners': np.hstack([run.corner_pos, run.corner_vel, run.corner_acc]),
        'suspension/deflection': np.hstack([run.deflection, run.deflection_rate]),
        'tyre/load': np.hstack([run.tyre_deflection, run.tyre_load]),
        'state': np.hstack([run.position, run.velocity]),
        'actuator/force': run.force,
    }


@pytest.fixture
def topic_rows():
    """`_topic_rows`: RunData -> {topic: (n, values) array}."""
    return _topic_rows


def _fail_skip(report, item=None) -> None:
    if item is not None and item.get_closest_marker('ros') is None:
        return
    if REQUIRE_ROS and report.skipped and not hasattr(report, 'wasxfail'):
        reason = report.longrepr[2] if isinstance(report.longrepr, tuple) else report.longrepr
        report.outcome = 'failed'
        report.longrepr = f'HALFCAR_REQUIRE_ROS=1 and this was skipped: {reason}'


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    _fail_skip(outcome.get_result(), item)


@pytest.hookimpl(hookwrapper=True)
def pytest_make_collect_report(collector):
    outcome = yield
    _fail_skip(outcome.get_result())
