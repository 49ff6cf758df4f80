"""Parameter tables shared by the ROS nodes and the embedded graph.

One `ParamSpec` per ROS parameter: its default, unit, allowed range and whether
it may change at run time.  The node layer turns the specs into rclpy
``ParameterDescriptor`` objects; the embedded graph validates YAML and
``--set`` overrides against the very same specs, so both refuse the same
values with the same message.

This module is ROS-free; the road and controller packages import
`ParamSpec` from here so that there is one definition of "a parameter".
"""

from __future__ import annotations

import math
import reprlib
from dataclasses import dataclass
from typing import Any, Iterable, Mapping, Sequence

DOUBLE = 'double'
DOUBLE_PAIR = 'double_pair'
INTEGER = 'integer'
STRING = 'string'
MAX_TEXT = 4096
"""Longest free-text value (a string parameter without choices: a file path)."""
BOOL = 'bool'


class ParameterError(ValueError):
    """A parameter value outside its allowed range, or an unknown name."""


SHOWN_CHARS = 40
"""Longest repr of a value echoed in a message; longer ones are cut and their length given."""


_REPR = reprlib.Repr()
_REPR.maxlevel, _REPR.maxlist, _REPR.maxtuple, _REPR.maxdict = 3, 6, 6, 6
_REPR.maxstring = _REPR.maxother = 2 * SHOWN_CHARS


def shown(value: Any) -> str:
    """`value` as a message shows it: its repr, cut to `SHOWN_CHARS` characters.

    Containers go through `reprlib`, so a huge (or alias-shared) structure costs
    no more than a small one.
    """
    try:
        if isinstance(value, (list, tuple, dict, set, frozenset)):
            text = _REPR.repr(value)
        else:
            text = repr(value)
    except ValueError:  # an int beyond sys.get_int_max_str_digits()
        return f'<an integer of {value.bit_length()} bits>'
    if len(text) <= SHOWN_CHARS:
        return text
    return f'{text[:SHOWN_CHARS - 8]}... ({len(text)} characters)'


@dataclass(frozen=True)
class ParamSpec:
    """Declaration of one parameter.

    Parameters
    ----------
    name : str
        ROS parameter name (snake_case).
    default : float, int, str, bool or tuple of two floats
        Default value; pairs are ``(front, rear)``.
    description : str
        What it is, with its SI unit.
    kind : str
        One of ``double``, ``double_pair``, ``integer``, ``string``, ``bool``.
    low, high : float, optional
        Inclusive numeric bounds (for pairs, of each element).
    choices : tuple of str, optional
        Allowed values of a string parameter; none: any text of up to `MAX_TEXT`
        characters without NUL (a file path).
    read_only : bool
        True when the value may not change while the node runs.
    """

    name: str
    default: Any
    description: str
    kind: str = DOUBLE
    low: float | None = None
    high: float | None = None
    choices: tuple[str, ...] = ()
    read_only: bool = True

    def allowed(self) -> str:
        """Human-readable allowed range, used in every error message."""
        if self.kind == STRING:
            if not self.choices:
                return f'a text of 0 to {MAX_TEXT} characters (no NUL)'
            return 'one of ' + ', '.join(self.choices)
        if self.kind == BOOL:
            return 'true or false'
        lo = '-inf' if self.low is None else f'{self.low:g}'
        hi = 'inf' if self.high is None else f'{self.high:g}'
        rng = f'[{lo}, {hi}]'
        if self.kind == DOUBLE_PAIR:
            return f'two finite numbers [front, rear], each in {rng}'
        if self.kind == INTEGER:
            return f'an integer in {rng}'
        return f'a finite number in {rng}'

    def _fail(self, node: str, value: Any) -> ParameterError:
        where = f'{node}.{self.name}' if node else self.name
        return ParameterError(f'{where} = {shown(value)} is not allowed: '
                              f'expected {self.allowed()}')

    def _check_number(self, node: str, value: Any, whole: Any) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self._fail(node, whole)
        try:
            value = float(value)
        except OverflowError:  # an int beyond the doubles
            raise self._fail(node, whole) from None
        if not math.isfinite(value):
            raise self._fail(node, whole)
        if (self.low is not None and value < self.low) or (
                self.high is not None and value > self.high):
            raise self._fail(node, whole)
        return value

    def validate(self, value: Any, node: str = '') -> Any:
        """Return `value` normalised to the spec's kind, or raise `ParameterError`."""
        if self.kind == STRING:
            if not isinstance(value, str) or (value not in self.choices if self.choices else (
                    len(value) > MAX_TEXT or '\0' in value)):
                raise self._fail(node, value)
            return value
        if self.kind == BOOL:
            if not isinstance(value, bool):
                raise self._fail(node, value)
            return value
        if self.kind == INTEGER:
            if isinstance(value, float) and value.is_integer():
                value = int(value)
            if isinstance(value, bool) or not isinstance(value, int):
                raise self._fail(node, value)
            self._check_number(node, value, value)
            return value
        if self.kind == DOUBLE_PAIR:
            if isinstance(value, (int, float)) and not isinstance(value, bool):
                value = (value, value)
            if not isinstance(value, Sequence) or isinstance(value, str) or len(value) != 2:
                raise self._fail(node, value)
            return tuple(self._check_number(node, v, value) for v in value)
        return self._check_number(node, value, value)


def parse_value(text: str, what: str = 'value') -> Any:
    """Parse a ``--set`` or ``--grid`` value the way YAML would (numbers, lists, true/false).

    A quoted scalar is a string, as rcl_yaml_param_parser reads a parameter file
    (``"500"`` is refused for a number parameter); an unquoted ``nan``/``inf`` is
    a float, as rcl's ``strtod`` reads it; ``0x1F4`` is the integer 500 (YAML's
    hex, and rcl's ``strtol(value, &end, 0)``).

    Refuses, with one `ParameterError` line, what is not YAML, longer than
    1000 characters or uses aliases (a value has no use for them, and they are
    how a few bytes become gigabytes).
    """
    import yaml  # local: only the CLI path needs it

    if len(text) > 1000:
        raise ParameterError(f'{what} {shown(text)}: longer than 1000 characters')
    try:
        events = list(yaml.parse(text))
        aliases = any(isinstance(e, yaml.AliasEvent) for e in events)
        value = None if aliases else yaml.safe_load(text)
    except (yaml.YAMLError, ValueError, OverflowError) as err:
        problem = ' '.join(str(err).split()).replace(' in "<unicode string>",', ' at')[:160]
        raise ParameterError(f'{what} {shown(text)}: not a YAML value ({problem})') from None
    if aliases:
        raise ParameterError(f'{what} {shown(text)}: YAML aliases are not allowed in a value')
    plain = [e.style for e in events if isinstance(e, yaml.ScalarEvent)] == [None]
    if isinstance(value, str) and plain:
        try:  # 'nan', 'inf': numbers to YAML's eye only as '.nan'; rcl's strtod reads them
            return float(value)
        except ValueError:
            pass
    return value


def resolve(specs: Iterable[ParamSpec], overrides: Mapping[str, Any] | None = None,
            node: str = '') -> dict[str, Any]:
    """Defaults of `specs` with `overrides` applied, every value validated.

    Raises
    ------
    ParameterError
        For an unknown name or an out-of-range value; the message names the
        parameter, the value and the allowed range.
    """
    table = {s.name: s for s in specs}
    values = {name: spec.validate(spec.default, node) for name, spec in table.items()}
    for name, value in (overrides or {}).items():
        if name not in table:
            where = f'{node}.{name}' if node else name
            raise ParameterError(f'{where[:80]} is not a parameter: expected one of '
                                 f'{", ".join(sorted(table))}')
        values[name] = table[name].validate(value, node)
    return values


PLANT_PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec('sprung_mass', 500.0, 'body mass M [kg]; the paper varies it over 450-550',
              low=100.0, high=3000.0),
    ParamSpec('pitch_inertia', 910.0, 'body pitch inertia J [kg m^2]', low=50.0, high=20000.0),
    ParamSpec('a', 1.5, 'centre of mass to front axle [m]', low=0.2, high=5.0),
    ParamSpec('b', 1.5, 'centre of mass to rear axle [m]', low=0.2, high=5.0),
    ParamSpec('suspension_stiffness', (1.0e4, 1.0e4), 'suspension springs k_f1, k_r1 [N/m]',
              DOUBLE_PAIR, low=1.0e2, high=1.0e7),
    ParamSpec('suspension_damping', (1000.0, 1000.0), 'suspension dampers b_f, b_r [N s/m]',
              DOUBLE_PAIR, low=0.0, high=1.0e6),
    ParamSpec('tyre_stiffness', (1.0e5, 1.0e5), 'tyre springs k_f2, k_r2 [N/m]',
              DOUBLE_PAIR, low=1.0e3, high=1.0e8),
    ParamSpec('unsprung_mass', (30.0, 30.0), 'wheel masses m_t1, m_t2 [kg]; paper range 27-33',
              DOUBLE_PAIR, low=1.0, high=500.0),
    ParamSpec('deflection_limit', 0.1, 'suspension travel limit z_max of eq. (8) [m]',
              low=1.0e-3, high=1.0),
    ParamSpec('force_limit', 2500.0, 'actuator limit u_max of eq. (10) [N]; the plant clamps to it',
              low=0.0, high=1.0e6),
    ParamSpec('rate_hz', 1000, 'integration and publishing rate [Hz]; dt = 1/rate_hz',
              INTEGER, low=100, high=20000),
    ParamSpec('mode', 'lockstep', 'lockstep: step when the command arrives, publish /clock; '
              'realtime: wall timer at rate_hz', STRING, choices=('lockstep', 'realtime')),
    ParamSpec('command_timeout', 0.02, 'a command older than this [s, sim time] is replaced by '
              'u = 0 (the passive fail-safe)', low=1.0e-3, high=10.0),
)

PLANT_NODE_PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec('duration', 0.0, 'simulated time to run [s]; the plant stops stepping after '
              'round(duration * rate_hz) steps and exits; 0 runs until stopped',
              low=0.0, high=86400.0),
    ParamSpec('lockstep_wait', 1.0, 'wall time [s] between the warnings while the plant waits '
              'for the road sample or the command of a step (it never steps without them)',
              low=1.0e-2, high=60.0),
    ParamSpec('lockstep_timeout', 30.0, 'wall time [s] after which a step still waiting for its '
              'road sample or command ends the run with exit status 1; 0 waits forever',
              low=0.0, high=86400.0),
    ParamSpec('realtime_hold', 0.1, 'realtime: the longest wall time [s] a due tick waits for '
              'the answer to the previous outputs before it steps with the held command (a '
              'stale command); 0 keeps the schedule and never waits', low=0.0, high=10.0),
    ParamSpec('wait_for_recorder', False, 'before step 0, also wait until a recorder '
              'subscribes to every recorded topic', BOOL),
    ParamSpec('report_period', 5.0, 'wall time between progress reports [s]',
              low=0.5, high=3600.0),
)
"""Node-only parameters of plant_node: lockstep and run control, which the embedded graph
accepts in a parameter file and has no use for."""
