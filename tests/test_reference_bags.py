"""Regression against the reference bags: ``halfcar replay --open-loop`` on each of them.

bags/reference/ holds 3 roads x 4 controllers, 0.5 s each, made by
bags/reference/make.sh with the default gains.  Replaying a bag's plant
samples through today's controller must give the bag's forces; a change of
any active gain by 1 % fails here, naming the first step and the size of the
difference (and exits 1).  When a controller changes on purpose, run
``halfcar regress --update bags/reference`` (or ./dev.sh reference) and commit
the new bags with the change.
"""

import io
import json
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import pytest

from halfcar_bringup.cli import main as cli
from halfcar_controller import registry

REFERENCE = Path(__file__).resolve().parents[1] / 'bags' / 'reference'
CONTROLLERS = ('passive', 'pid', 'ipid', 'mfaflc')
ROADS = ('bump', 'sine', 'random')
TOLERANCE_N = 1e-6
"""Force difference [N] taken as a change: far above rounding, far below what 1 % of a gain does."""


def difference(bag: Path, controller: str, sets=()) -> str | None:
    """None when `controller` reproduces the forces of `bag`, else one line saying where not."""
    argv = ['replay', str(bag), '--controller', controller, '--open-loop', '--json',
            '--tolerance', str(TOLERANCE_N)]
    for item in sets:
        argv += ['--set', item]
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        status = cli.main(argv)
    report = json.loads(out.getvalue())
    k = report['first_differing_step']
    assert status == (0 if k is None else 1), err.getvalue()   # the exit status is the verdict
    if k is None:
        return None
    largest = max(report['max_abs_force_difference_front_N'],
                  report['max_abs_force_difference_rear_N'])
    return (f'{bag.name}: {controller} differs from the reference from step {k} '
            f'(t = {k * 1e-3:.3f} s), by {report["first_difference_N"]:+.6g} N on the '
            f'{report["first_difference_wheel"]} wheel (largest difference {largest:.6g} N); '
            'if the change is meant, regenerate with halfcar regress --update bags/reference')


def test_the_reference_bags_are_all_there_and_small():
    bags = sorted(p.name for p in REFERENCE.iterdir() if (p / 'metadata.yaml').exists())
    assert bags == sorted(f'{c}_{r}' for c in CONTROLLERS for r in ROADS)
    size = sum(f.stat().st_size for f in REFERENCE.rglob('*') if f.is_file())
    assert size < 4_000_000


@pytest.mark.parametrize('controller', CONTROLLERS)
@pytest.mark.parametrize('road', ROADS)
def test_todays_controller_reproduces_the_reference_forces(controller, road):
    failure = difference(REFERENCE / f'{controller}_{road}', controller)
    assert failure is None, failure


ACTIVE_GAINS = {
    'pid': ['kp', 'ki', 'kd', 'alpha'],
    'ipid': ['kp', 'ki', 'alpha', 'eso_bandwidth'],
    'mfaflc': ['alpha', 'eso_bandwidth', 'fo_order', 'fo_gain', 'fo_exponent', 'eta1', 'eta2',
               'boundary_layer', 'gamma', 'theta_max', 'e_modification', 'fuzzy_int_range',
               'fuzzy_washout', 'fuzzy_err_range', 'fuzzy_sigma_ratio', 'fo_filter_hz'],
}
"""Gains that act within 0.5 s on the sine road and are not 0 by default (travel protection
and a 1 s fractional memory do not act there: a 1 % change is not seen)."""


@pytest.mark.parametrize('controller, gain', [(c, g) for c, gs in ACTIVE_GAINS.items()
                                              for g in gs])
def test_a_one_percent_change_of_a_gain_fails_loudly(controller, gain):
    entry = registry.get(controller)
    spec = {s.name: s for s in entry.parameters}[gain]
    assert spec.default != 0
    value = spec.default * 1.01
    if spec.high is not None and value > spec.high:
        value = spec.default * 0.99
    failure = difference(REFERENCE / f'{controller}_sine', controller,
                         [f'{entry.node_name}.{gain}={value!r}'])
    assert failure is not None, f'{controller}.{gain} changed by 1 % went unnoticed'
    assert 'from step ' in failure and ' N on the ' in failure
