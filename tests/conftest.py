"""Suite-wide switches.

``HALFCAR_REQUIRE_ROS=1`` (CI's ROS 2 leg) turns every skip of a ``ros``-marked test, and
every module skipped at collection, into a failure: there the rclpy tests must run. A test
that skips for another reason (e.g. root ignores a read-only directory) still skips.
"""

from __future__ import annotations

import os

import pytest

REQUIRE_ROS = os.environ.get('HALFCAR_REQUIRE_ROS') == '1'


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
