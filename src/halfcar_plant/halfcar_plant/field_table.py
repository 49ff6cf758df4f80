"""What every recorded value means: `SIGNALS` (meaning and SI unit of each `RunData` field)
and `field_rows`, the field table of a bag (one row per topic, message array and joint).

Six of the seven topics overload ``sensor_msgs/JointState`` (``tyre/load``: position = tyre
deflection, effort = tyre load), so a bag says what each array holds: halfcar's bag writer and
the ``ros2 bag record`` wrappers store `fields_json` in the bag's custom data under
`FIELDS_KEY`; ``halfcar fields BAG`` prints it.  The table is derived, never written out:
which array carries which field is `topics.FIELDS`, what a field means is `SIGNALS`, whose
text is also each `RunData` field's docstring (`Signal.doc`; tests/test_fields.py checks them).

Standard library only, like `topics`: the recorder wrappers read it.
"""

from __future__ import annotations

import json
import types
from typing import Mapping, NamedTuple

from halfcar_plant.topics import FIELDS, TOPICS

FIELDS_KEY = 'halfcar.fields'
"""The custom-data key (metadata.yaml and the MCAP ``halfcar`` record) of the field table."""
FIELDS_VERSION = 1
"""Version of the stored table's JSON shape (`fields_json`)."""


class Signal(NamedTuple):
    """Meaning and SI unit of one `RunData` field, column by column."""

    meaning: str
    """what the field holds (every column)"""
    units: tuple[str, ...]
    """SI unit of each column; one entry when all columns share it"""
    columns: tuple[str, ...] = ()
    """the symbol of each column (``[front, rear]``, or the four coordinates); () for scalars"""

    def unit(self, i: int) -> str:
        """The unit of column `i`."""
        return self.units[i] if len(self.units) > 1 else self.units[0]

    def column_meaning(self, i: int) -> str:
        """The meaning of column `i`: the field's, with that column's symbol."""
        return f'{self.meaning}: {self.columns[i]}' if self.columns else self.meaning

    @property
    def doc(self) -> str:
        """The text of the `RunData` field's docstring, before its shape."""
        cols = f': {", ".join(self.columns)}' if self.columns else ''
        return f'{self.meaning}{cols} [{", ".join(self.units)}]'


SIGNALS: Mapping[str, Signal] = types.MappingProxyType({
    't': Signal('sample time, the header.stamp of every topic', ('s',)),
    'road': Signal('road height under the wheel', ('m',), ('z01', 'z02')),
    'road_rate': Signal('rate of the road height under the wheel', ('m/s',),
                        ("z01'", "z02'")),
    'heave_acc': Signal('body heave acceleration at the centre of mass, positive up',
                        ('m/s^2',)),
    'pitch_acc': Signal('body pitch acceleration, positive front up', ('rad/s^2',)),
    'corner_pos': Signal('body corner height, positive up', ('m',),
                         ('z1 (zc + a sin theta)', 'z2 (zc - b sin theta)')),
    'corner_vel': Signal("body corner velocity, the controllers' measured output y", ('m/s',),
                         ("z1'", "z2'")),
    'corner_acc': Signal('body corner acceleration', ('m/s^2',), ("z1''", "z2''")),
    'deflection': Signal('suspension deflection, positive in extension', ('m',),
                         ('z1 - zf', 'z2 - zr')),
    'deflection_rate': Signal('suspension deflection rate', ('m/s',),
                              ("z1' - zf'", "z2' - zr'")),
    'tyre_deflection': Signal('tyre deflection', ('m',), ('zf - z01', 'zr - z02')),
    'tyre_load': Signal('dynamic tyre load, positive adds to the static load', ('N',),
                        ('kt (z01 - zf)', 'kt (z02 - zr)')),
    'position': Signal('displacement from static equilibrium', ('m', 'rad', 'm', 'm'),
                       ('zc body heave (up)', 'theta body pitch (front up)',
                        'zf front wheel (up)', 'zr rear wheel (up)')),
    'velocity': Signal('rate of the displacement', ('m/s', 'rad/s', 'm/s', 'm/s'),
                       ("zc' heave rate", "theta' pitch rate", "zf' front wheel rate",
                        "zr' rear wheel rate")),
    'force': Signal('actuator force as applied (saturated), positive pushes the body up and '
                    'the wheel down', ('N',), ('u1', 'u2')),
})
"""`RunData` field -> its `Signal`: the one table of what each recorded value means."""


class FieldRow(NamedTuple):
    """One value of a recorded message: where it sits and what it means."""

    topic: str
    """topic name relative to the bag's namespace (``tyre/load``)"""
    type: str
    """ROS message type"""
    array: str
    """the message field: a JointState array (``effort``) or an AccelStamped component"""
    joint: str
    """the joint name at this index of the array; '' for ``body/accel``"""
    field: str
    """the `RunData` field it fills"""
    unit: str
    """SI unit"""
    meaning: str


COLUMNS = FieldRow._fields
"""The columns of the table, in order (the header of every rendering and of the JSON)."""


def field_rows() -> tuple[FieldRow, ...]:
    """Every recorded value, topic by topic in recording order, array by array, joint by joint."""
    rows = []
    for topic, f in FIELDS.items():
        for array, source in zip(f.arrays, f.sources):
            sig = SIGNALS[source]
            for i, joint in enumerate(f.names or ('',)):
                rows.append(FieldRow(topic, TOPICS[topic], array, joint, source, sig.unit(i),
                                     sig.column_meaning(i)))
    return tuple(rows)


def fields_json(rows: tuple[FieldRow, ...] | None = None) -> str:
    """The table as compact JSON (one line, no ``=``: ``ros2 bag record --custom-data KEY=VALUE``
    keeps only the text before a second ``=``)."""
    doc = {'version': FIELDS_VERSION, 'columns': list(COLUMNS),
           'rows': [list(r) for r in (field_rows() if rows is None else rows)]}
    return json.dumps(doc, separators=(',', ':'))


def record_custom_data() -> str:
    """``KEY=VALUE`` of the table for ``ros2 bag record --custom-data`` (run_graph.sh and
    ``halfcar_record`` pass it)."""
    return f'{FIELDS_KEY}={fields_json()}'


def parse_fields(text: str) -> tuple[FieldRow, ...]:
    """The rows of a stored table (`fields_json`); ValueError, one line, when it is not one."""
    try:
        doc = json.loads(text)
    except ValueError:
        raise ValueError(f'{FIELDS_KEY} is not JSON') from None
    if not isinstance(doc, dict) or doc.get('version') != FIELDS_VERSION:
        raise ValueError(f'{FIELDS_KEY}: expected an object with version {FIELDS_VERSION}')
    if doc.get('columns') != list(COLUMNS):
        raise ValueError(f'{FIELDS_KEY}: expected the columns {", ".join(COLUMNS)}')
    rows = doc.get('rows')
    if not isinstance(rows, list) or not all(
            isinstance(r, list) and len(r) == len(COLUMNS) and all(isinstance(v, str) for v in r)
            for r in rows):
        raise ValueError(f'{FIELDS_KEY}: rows must be lists of {len(COLUMNS)} strings')
    return tuple(FieldRow(*r) for r in rows)
