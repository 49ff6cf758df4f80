"""The controllers by name: their parameter tables and factories.

``halfcar run --controller NAME``, the ``NAME_node`` executables and the
embedded graph all look controllers up here, so that a controller added in
one place is available everywhere.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, Callable, Mapping

from halfcar_plant.parameters import BOOL, ParamSpec, resolve

from halfcar_controller.base import PassiveController
from halfcar_controller.ipid import IPIDController
from halfcar_controller.mfaflc import MFAFLCController
from halfcar_controller.pid import PIDController, TravelReference
from halfcar_controller.policy import PolicyController

FORCE_LIMIT = ParamSpec('force_limit', 2500.0,
                        'saturation of the commanded force |u| [N], eq. (10)', low=0.0, high=1.0e6)

PASSIVE_PARAMETERS: tuple[ParamSpec, ...] = (FORCE_LIMIT,)


def _tunable(*specs: ParamSpec) -> tuple[ParamSpec, ...]:
    """`specs` as run-time settable (``ros2 param set``); the force limit stays fixed."""
    return tuple(s if s is FORCE_LIMIT else replace(s, read_only=False) for s in specs)


# --- shared gains: the paper's one set (section 4), and the ultra-local model's alpha
_KP = ParamSpec('kp', 18.1409, 'proportional gain kp of the error e = y* - y [1/s] (paper, '
                'section 4); the force is kp e / alpha', low=0.0, high=1.0e4)
_KI = ParamSpec('ki', 18.1413, 'integral gain ki of int(e) [1/s^2] (paper, section 4)',
                low=0.0, high=1.0e5)
_KD = ParamSpec('kd', 0.0021, 'derivative gain kd of de/dt [no unit] (paper, section 4); '
                'de/dt from the measured corner acceleration', low=0.0, high=10.0)
_ALPHA = ParamSpec('alpha', 0.1, 'input gain alpha of the ultra-local model y\' = F + alpha u '
                   '[m/s^2 per N], eq. (11); also scales the PID gains to a force',
                   low=1.0e-6, high=100.0)
_TRAVEL = (
    ParamSpec('travel_protection', True, 'beyond the paper: near the travel limit, ask the body '
              'corner to follow its wheel (y* != 0); false = the paper-only controller', BOOL),
    ParamSpec('travel_start', 0.07, 'deflection |d| [m] beyond which travel protection acts '
              '(limit 0.1 m)', low=0.0, high=1.0),
    ParamSpec('travel_rate', 20.0, 'travel protection reference gain [1/s]: y* = -rate '
              '(d - start sgn d) beyond start', low=0.0, high=1.0e4),
)

PID_PARAMETERS: tuple[ParamSpec, ...] = _tunable(FORCE_LIMIT, _KP, _KI, _KD, _ALPHA, *_TRAVEL)

IPID_PARAMETERS: tuple[ParamSpec, ...] = _tunable(
    FORCE_LIMIT, _KP, _KI,
    ParamSpec('kd', 0.0, 'derivative gain kd [no unit] of the iPID form; 0 = the paper\'s '
              'iPI of eq. (12)', low=0.0, high=10.0),
    _ALPHA,
    ParamSpec('eso_bandwidth', 81.0, 'linear ESO bandwidth w0 [rad/s] (poles at -w0) '
              'estimating F of y\' = F + alpha u', low=1.0, high=2000.0),
    *_TRAVEL,
)

MFAFLC_PARAMETERS: tuple[ParamSpec, ...] = _tunable(
    FORCE_LIMIT, _ALPHA,
    ParamSpec('eso_bandwidth', 100.0, 'linear ESO bandwidth w0 [rad/s] of the MFAFLC',
              low=1.0, high=2000.0),
    ParamSpec('fo_order', 1.5, 'order lambda of the fractional surface (19), 1 < lambda < 2 '
              '[no unit]', low=1.001, high=1.999),
    ParamSpec('fo_gain', 1.0, 'gain k of the surface s = e + k D^(lambda-1) sig(e)^a '
              '[s^(lambda-1), for a = 1]', low=0.0, high=100.0),
    ParamSpec('fo_exponent', 1.0, 'exponent a of sig(e)^a = |e|^a sgn(e) [no unit]',
              low=0.01, high=5.0),
    ParamSpec('eta1', 3.0, 'linear reaching gain eta1 [1/s] of (29)', low=0.0, high=1.0e4),
    ParamSpec('eta2', 0.2, 'robust gain eta2 [m/s^2] of (29), > the fuzzy approximation error',
              low=0.0, high=1.0e3),
    ParamSpec('boundary_layer', 0.02, 'width phi [m/s] of the boundary layer: sat(s/phi) '
              'replaces sgn(s)', low=1.0e-9, high=10.0),
    ParamSpec('gamma', 1.0e4, 'adaptation gain gamma of theta\' = gamma s psi(x), (31) '
              '[1/s^2]: m/s^2 of consequent per s, per m/s of s; 0 = fuzzy part off',
              low=0.0, high=1.0e7),
    ParamSpec('theta_max', 3.0, 'projection bound |theta_l| <= theta_max on each fuzzy '
              'consequent [m/s^2]; the fuzzy force stays below 2 theta_max / alpha',
              low=0.0, high=1.0e4),
    ParamSpec('e_modification', 10.0, 'e-modification nu [1/m] of the adaptive law: theta '
              'decays at nu |s| while the sliding error is large, not at rest', low=0.0,
              high=1.0e4),
    ParamSpec('fuzzy_int_range', 0.01, 'outermost membership centre of x1, the washed-out '
              'int(e) [m]; five Gaussians evenly spaced on [-range, range]',
              low=1.0e-6, high=10.0),
    ParamSpec('fuzzy_washout', 2.0, 'washout rate w [1/s] of x1\' = e - w x1: x1 is the '
              'corner displacement over the last ~1/w s, not since the start', low=0.0,
              high=1.0e3),
    ParamSpec('fuzzy_err_range', 0.05, 'outermost membership centre of x2 = e [m/s]',
              low=1.0e-6, high=100.0),
    ParamSpec('fuzzy_inputs', 'error', 'inputs of the fuzzy rule base: error = (washed-out '
              'int(e) [m], e [m/s]); suspension = (deflection d [m], its rate [m/s]); the two '
              'ranges above are the outermost centres of x1 and x2', kind='string',
              choices=('error', 'suspension')),
    ParamSpec('fuzzy_input_hz', 0.0, 'corner frequency [Hz] of a first-order low-pass on the '
              'suspension inputs of the rule base; 0 = off', low=0.0, high=500.0),
    ParamSpec('fuzzy_sigma_ratio', 0.5, 'Gaussian width / centre spacing [no unit]',
              low=0.05, high=10.0),
    ParamSpec('fo_filter_hz', 50.0, 'corner frequency [Hz] of a first-order low-pass on sig(e)^a '
              'before the GL derivatives (band-limited fractional differentiator); 0 = off',
              low=0.0, high=500.0),
    ParamSpec('gl_memory', 1.0, 'short-memory window of the Grunwald-Letnikov derivative [s]',
              low=1.0e-3, high=60.0),
    *_TRAVEL,
)

POLICY_PARAMETERS: tuple[ParamSpec, ...] = _tunable(
    FORCE_LIMIT,
    ParamSpec('policy_file', '', 'policy .npz (a linear or small tanh MLP policy on the '
              'normalised measurement, docs/gym.md); empty = the policy trained in the '
              'repository (halfcar_controller/policies/linear_v0.npz)', kind='string'),
)

PAPER_CONTROLLERS = ('passive', 'pid', 'ipid', 'mfaflc')
"""The paper's four controllers (what compare runs by default); `CONTROLLERS` has more."""


@dataclass(frozen=True)
class ControllerEntry:
    """A controller: its node name, ROS parameters and a factory from validated values."""

    name: str
    parameters: tuple[ParamSpec, ...]
    factory: Callable[[Mapping[str, Any]], Any]

    @property
    def node_name(self) -> str:
        """The ROS node (and executable) name, e.g. ``pid_node``."""
        return f'{self.name}_node'

    def create(self, overrides: Mapping[str, Any] | None = None):
        """A fresh controller with `overrides` validated against the parameter table."""
        return self.factory(resolve(self.parameters, overrides, node=self.node_name))


def _passive(values):
    return PassiveController(values['force_limit'])


def _travel(values):
    if not values['travel_protection']:
        return None
    return TravelReference(values['travel_start'], values['travel_rate'])


def _pid(values):
    return PIDController(values['kp'], values['ki'], values['kd'], values['alpha'],
                         values['force_limit'], _travel(values))


def _ipid(values):
    return IPIDController(values['kp'], values['ki'], values['kd'], values['alpha'],
                          values['eso_bandwidth'], values['force_limit'], _travel(values))


def _mfaflc(values):
    v = values
    return MFAFLCController(
        v['alpha'], v['eso_bandwidth'], v['fo_order'], v['fo_gain'], v['fo_exponent'],
        v['eta1'], v['eta2'], v['boundary_layer'], v['gamma'], v['theta_max'],
        v['e_modification'], v['fuzzy_int_range'], v['fuzzy_err_range'],
        v['fuzzy_sigma_ratio'], v['gl_memory'], v['force_limit'], _travel(v),
        v['fo_filter_hz'], v['fuzzy_washout'], int(v['fuzzy_inputs'] == 'suspension'),
        v['fuzzy_input_hz'])


def _policy(values):
    return PolicyController(values['policy_file'], values['force_limit'])


CONTROLLERS: dict[str, ControllerEntry] = {
    'passive': ControllerEntry('passive', PASSIVE_PARAMETERS, _passive),
    'pid': ControllerEntry('pid', PID_PARAMETERS, _pid),
    'ipid': ControllerEntry('ipid', IPID_PARAMETERS, _ipid),
    'mfaflc': ControllerEntry('mfaflc', MFAFLC_PARAMETERS, _mfaflc),
    'policy': ControllerEntry('policy', POLICY_PARAMETERS, _policy),
}


def get(name: str) -> ControllerEntry:
    """The entry called `name`, or a `ValueError` listing the known controllers."""
    try:
        return CONTROLLERS[name]
    except KeyError:
        raise ValueError(f'controller {name!r} is not known: expected one of '
                         f'{", ".join(CONTROLLERS)}') from None
