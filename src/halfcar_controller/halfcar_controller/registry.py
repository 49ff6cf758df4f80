"""The controllers by name: their parameter tables and factories.

``halfcar run --controller NAME``, the ``NAME_node`` executables and the
embedded graph all look controllers up here, so that a controller added in
one place is available everywhere.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from dataclasses import fields as dataclass_fields
from typing import Any, Callable, Mapping

import numpy as np

from halfcar_plant.parameters import BOOL, INTEGER, ParameterError, ParamSpec, resolve

from halfcar_controller.base import PassiveController
from halfcar_controller.hinf import HinfController, HinfWeights
from halfcar_controller.ipid import IPIDController
from halfcar_controller.lqr import LQGController, LQRController, lqr_gain
from halfcar_controller.mfaflc import MFAFLCController
from halfcar_controller.mpc import MPCSettings, PreviewMPC, sensor_sigma
from halfcar_controller.pid import PIDController, TravelReference
from halfcar_controller.policy import PolicyController
from halfcar_controller.skyhook import SkyhookController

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


# --- skyhook, groundhook, hybrid (docs/controllers.md, "Skyhook, groundhook and hybrid")
_SKY = ParamSpec('sky_damping', 2000.0, 'skyhook coefficient c_sky [N s/m]: u = -c_sky times '
                 'the body corner velocity (0.63 of the body corner\'s critical 3162)',
                 low=0.0, high=1.0e5)
_GND = ParamSpec('ground_damping', 1000.0, 'groundhook coefficient c_gnd [N s/m]: u = +c_gnd '
                 'times the wheel velocity (0.28 of the wheel\'s critical 3633)',
                 low=0.0, high=1.0e5)
_SEMI = (
    ParamSpec('semi_active', False, 'true: only the force of a controllable damper in '
              '[damping_min, damping_max] (u d\' <= 0); false: an active actuator', BOOL),
    ParamSpec('damping_min', 0.0, 'semi-active damper: least coefficient c_min [N s/m], in '
              'parallel with the passive damper', low=0.0, high=1.0e5),
    ParamSpec('damping_max', 3000.0, 'semi-active damper: largest coefficient c_max [N s/m] '
              '(>= damping_min)', low=0.0, high=1.0e5),
)
SKYHOOK_PARAMETERS: tuple[ParamSpec, ...] = _tunable(FORCE_LIMIT, _SKY, *_SEMI)
GROUNDHOOK_PARAMETERS: tuple[ParamSpec, ...] = _tunable(FORCE_LIMIT, _GND, *_SEMI)
HYBRID_PARAMETERS: tuple[ParamSpec, ...] = _tunable(
    FORCE_LIMIT, _SKY, replace(_GND, default=500.0, description=_GND.description.replace(
        '0.28', '0.14')), *_SEMI)

# --- LQR / LQG (docs/controllers.md, "LQR" and "LQG"): weights of the quadratic cost
_LQR_WEIGHTS = (
    ParamSpec('heave_weight', 1.0, 'LQR weight q_h on zc\'\'^2 [s^4/m^2]', low=0.0, high=1.0e3),
    ParamSpec('pitch_weight', 1.0, 'LQR weight q_p on theta\'\'^2 [s^4/rad^2]', low=0.0,
              high=1.0e3),
    ParamSpec('travel_weight', 100.0, 'LQR weight q_d on each deflection^2 [1/m^2]', low=0.0,
              high=1.0e5),
    ParamSpec('tyre_weight', 1600.0, 'LQR weight q_t on each tyre deflection^2 [1/m^2] '
              '(road held at zero in the design)', low=0.0, high=1.0e6),
    ParamSpec('force_weight', 1.6e-7, 'LQR weight r on each force^2 [1/N^2]; > 0',
              low=1.0e-10, high=1.0e-4),
)
LQR_PARAMETERS: tuple[ParamSpec, ...] = _tunable(FORCE_LIMIT, *_LQR_WEIGHTS)

LQG_PARAMETERS: tuple[ParamSpec, ...] = _tunable(
    FORCE_LIMIT, *_LQR_WEIGHTS,
    ParamSpec('road_sigma', 1.0e-3, 'Kalman process noise: std of each road height per '
              'sample [m] (white, entering through the tyres); class D at 5 m/s moves '
              '1.4 mm a sample', low=1.0e-7, high=1.0e-1),
    ParamSpec('velocity_sigma', 1.0e-3, 'Kalman noise std of the corner velocities [m/s]',
              low=1.0e-6, high=1.0),
    ParamSpec('acceleration_sigma', 1.0e-2, 'Kalman noise std of the corner accelerations '
              '[m/s^2]', low=1.0e-5, high=10.0),
    ParamSpec('deflection_sigma', 1.0e-4, 'Kalman noise std of the deflections [m]',
              low=1.0e-7, high=1.0e-1),
    ParamSpec('deflection_rate_sigma', 1.0e-3, 'Kalman noise std of the deflection rates '
              '[m/s]', low=1.0e-6, high=1.0),
)


# --- H-infinity (docs/controllers.md, "H-infinity"): the weights of the generalised plant
HINF_PARAMETERS: tuple[ParamSpec, ...] = _tunable(
    FORCE_LIMIT,
    ParamSpec('heave_weight', 1.0, 'comfort weight Wc on zc\'\' below 8 Hz [s^2/m]',
              low=0.0, high=10.0),
    ParamSpec('pitch_weight', 1.0, 'comfort weight Wp on theta\'\' below 8 Hz [s^2/rad]',
              low=0.0, high=10.0),
    ParamSpec('tyre_weight', 20.0, 'road-holding weight Wt on each tyre deflection below '
              '20 Hz [1/m]', low=0.0, high=1000.0),
    ParamSpec('travel_weight', 10.0, 'weight kd on each suspension deflection [1/m]',
              low=0.0, high=1000.0),
    ParamSpec('force_weight', 4.0e-4, 'actuator weight ku on each force below the actuator '
              'bandwidth [1/N], 100 ku far above it', low=1.0e-4, high=1.0e-2),
    ParamSpec('actuator_hz', 5.0, 'actuator bandwidth [Hz]: the zero of the actuator weight '
              'Wu = ku (1 + s/wb) / (1 + s/(100 wb))', low=0.5, high=50.0),
)


# --- preview MPC (docs/controllers.md, "Preview MPC"): the LQR's stage cost, constraints,
# the rate and horizon, the road preview and the estimator's noise
MPC_PARAMETERS: tuple[ParamSpec, ...] = _tunable(
    FORCE_LIMIT,
    ParamSpec('heave_weight', 1.0, 'stage weight on zc\'\'^2 [s^4/m^2]', low=0.0, high=1.0e6),
    ParamSpec('pitch_weight', 1.0, 'stage weight on theta\'\'^2 [s^4/rad^2]', low=0.0,
              high=1.0e6),
    ParamSpec('travel_weight', 100.0, 'stage weight on each deflection^2 [1/m^2]', low=0.0,
              high=1.0e9),
    ParamSpec('tyre_weight', 1600.0, 'stage weight on each tyre deflection^2 [1/m^2]',
              low=0.0, high=1.0e9),
    ParamSpec('force_weight', 1.6e-7, 'stage weight on each force^2 [1/N^2]; > 0',
              low=1.0e-12, high=1.0e-3),
    ParamSpec('travel_limit', 0.08, 'soft constraint |deflection| <= travel_limit on the '
              'prediction [m] (plant limit 0.1)', low=0.001, high=1.0),
    ParamSpec('tyre_load_ratio', 0.6, 'soft constraint |dynamic tyre load| <= ratio x '
              'static load on the prediction [no unit] (1 = the wheel lifts)', low=0.01,
              high=10.0),
    ParamSpec('slack_weight', 1.0e4, 'cost of the slack of a soft constraint, linear and '
              'quadratic [per unit of the limit]', low=1.0, high=1.0e8),
    ParamSpec('horizon', 20, 'prediction horizon N [MPC steps of hold_steps x dt]',
              INTEGER, low=2, high=60),
    ParamSpec('hold_steps', 10, 'plant steps between two solves, the force held between '
              '[steps]: 10 = 100 Hz at 1 kHz', INTEGER, low=1, high=100),
    ParamSpec('preview', True, 'use the front wheel\'s road for the rear wheel, one '
              'wheelbase / speed later; false = every road held at its estimate', BOOL),
    ParamSpec('speed', 15.0, 'vehicle speed V [m/s] (an ECU reads it from the vehicle bus; '
              'a run takes road_node.speed)', low=0.5, high=60.0),
    ParamSpec('wheelbase', 3.0, 'axle distance [m] of the preview delay wheelbase / V (a '
              'run takes road_node.wheelbase)', low=0.4, high=10.0),
    ParamSpec('road_gq', 1024.0e-6, 'estimator: ISO 8608 Gq(n0) of the expected road '
              '[m^3]; class D = 1024e-6', low=1.0e-9, high=1.0),
    ParamSpec('velocity_sigma', 1.0e-3, 'estimator: noise std of the corner velocities '
              '[m/s]', low=1.0e-9, high=10.0),
    ParamSpec('acceleration_sigma', 1.0e-2, 'estimator: noise std of the corner '
              'accelerations [m/s^2]', low=1.0e-9, high=100.0),
    ParamSpec('deflection_sigma', 1.0e-4, 'estimator: noise std of the deflections [m]',
              low=1.0e-9, high=1.0),
    ParamSpec('deflection_rate_sigma', 1.0e-3, 'estimator: noise std of the deflection '
              'rates [m/s]', low=1.0e-9, high=10.0),
)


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


def _hook(name):
    def factory(v):
        if v['semi_active'] and v['damping_min'] > v['damping_max']:
            raise ParameterError(f'{name}_node.damping_min = {v["damping_min"]:g} is above '
                                 f'damping_max = {v["damping_max"]:g}: expected damping_min '
                                 '<= damping_max [N s/m]')
        return SkyhookController(v.get('sky_damping', 0.0), v.get('ground_damping', 0.0),
                                 v['semi_active'], v['damping_min'], v['damping_max'],
                                 v['force_limit'])
    return factory


def _designed(node, v, design):
    """`design()`, or one line naming every value of `v` when the Riccati solution fails."""
    try:
        return design()
    except ImportError as err:
        raise ParameterError(f'{node} designs its law with python-control, which this Python '
                             f'cannot import ({err}): pip install control') from None
    except Exception as err:   # python-control / scipy / numpy: many kinds, one message
        given = ', '.join(f'{k} = {x:g}' for k, x in v.items() if isinstance(x, float))
        raise ParameterError(f'{node}: no stabilising design for {given} ({type(err).__name__}'
                             f': {" ".join(str(err).split())[:120]}); expected weights and '
                             'noise levels nearer the defaults') from None


def _lqr_gain(v):
    return lqr_gain(v['heave_weight'], v['pitch_weight'], v['travel_weight'], v['tyre_weight'],
                    v['force_weight'])[0]


def _lqr(v):
    K = _designed('lqr_node', v, lambda: _lqr_gain(v))
    return LQRController(K, force_limit=v['force_limit'])


def _lqg(v):
    sigma = np.repeat([v['velocity_sigma'], v['acceleration_sigma'], v['deflection_sigma'],
                       v['deflection_rate_sigma']], 2)
    K = _designed('lqg_node', v, lambda: _lqr_gain(v))
    core = LQGController(K, v['road_sigma'], sigma, force_limit=v['force_limit'])
    _designed('lqg_node', v, lambda: core.design(1.0e-3))   # the filter at the nominal 1 ms
    return core


def _needs(node, what, build):
    """`build()`, or one line naming the packages a missing import of it needs."""
    try:
        return build()
    except ImportError as err:
        raise ParameterError(f'{node} needs {what}, which this Python cannot import ({err}): '
                             'see requirements.txt and dev.sh') from None


def _hinf(values):
    names = [s.name for s in HINF_PARAMETERS if s is not FORCE_LIMIT]
    weights = HinfWeights(**{n: float(values[n]) for n in names})
    try:
        return _needs('hinf_node', 'python-control and slycot', lambda: HinfController(
            weights, force_limit=values['force_limit']))
    except ParameterError:
        raise
    except ValueError as err:
        raise ParameterError(f'hinf_node: {err}') from None


def _mpc(v):
    names = [f.name for f in dataclass_fields(MPCSettings)]
    settings = MPCSettings(**{n: v[n] for n in names if n in v})
    return _needs('mpc_node', 'osqp and scipy', lambda: PreviewMPC(settings, sensor_sigma(
        v['velocity_sigma'], v['acceleration_sigma'], v['deflection_sigma'],
        v['deflection_rate_sigma'])))


def _policy(values):
    return PolicyController(values['policy_file'], values['force_limit'])


CONTROLLERS: dict[str, ControllerEntry] = {
    'passive': ControllerEntry('passive', PASSIVE_PARAMETERS, _passive),
    'pid': ControllerEntry('pid', PID_PARAMETERS, _pid),
    'ipid': ControllerEntry('ipid', IPID_PARAMETERS, _ipid),
    'mfaflc': ControllerEntry('mfaflc', MFAFLC_PARAMETERS, _mfaflc),
    'skyhook': ControllerEntry('skyhook', SKYHOOK_PARAMETERS, _hook('skyhook')),
    'groundhook': ControllerEntry('groundhook', GROUNDHOOK_PARAMETERS, _hook('groundhook')),
    'hybrid': ControllerEntry('hybrid', HYBRID_PARAMETERS, _hook('hybrid')),
    'lqr': ControllerEntry('lqr', LQR_PARAMETERS, _lqr),
    'lqg': ControllerEntry('lqg', LQG_PARAMETERS, _lqg),
    'hinf': ControllerEntry('hinf', HINF_PARAMETERS, _hinf),
    'mpc': ControllerEntry('mpc', MPC_PARAMETERS, _mpc),
    'policy': ControllerEntry('policy', POLICY_PARAMETERS, _policy),
}


def get(name: str) -> ControllerEntry:
    """The entry called `name`, or a `ValueError` listing the known controllers."""
    try:
        return CONTROLLERS[name]
    except KeyError:
        raise ValueError(f'controller {name!r} is not known: expected one of '
                         f'{", ".join(CONTROLLERS)}') from None
