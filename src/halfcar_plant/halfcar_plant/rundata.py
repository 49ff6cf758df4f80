"""Signals of a run: `RunData` (as recorded: the common currency of bags, metrics and figures)
and `Measurement` (one sample as the ECU sees it)."""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

if TYPE_CHECKING:  # the type only: reading a bag need not load the model's kernels
    from halfcar_plant.model import Outputs


class Measurement(NamedTuple):
    """One sample of the plant as the controller sees it (SPEC section 2).

    Each field has shape (2,) or (2, N): ``[front, rear]``.
    """

    corner_pos: Any
    """body corner heights z1, z2 [m] (``body/corners`` position)"""
    corner_vel: Any
    """body corner velocities [m/s]: the measured output y"""
    corner_acc: Any
    """body corner accelerations [m/s^2] (``body/corners`` effort)"""
    deflection: Any
    """suspension deflections z1 - zf, z2 - zr [m] (``suspension/deflection``)"""
    deflection_rate: Any
    """their rates [m/s]"""


@dataclass
class RunData:
    """Signals of one run, sample-major (row = sample, column = corner or coordinate).

    Every pair is ``[front, rear]``; all rows share the stamps `t`.  Each field's docstring
    is its `halfcar_plant.field_table.SIGNALS` entry (meaning, columns, SI units; a test
    keeps them equal), the text of a bag's field table.
    """

    t: np.ndarray
    """sample time, the header.stamp of every topic [s], (n,)"""
    road: np.ndarray
    """road height under the wheel: z01, z02 [m], (n, 2)"""
    road_rate: np.ndarray
    """rate of the road height under the wheel: z01', z02' [m/s], (n, 2)"""
    heave_acc: np.ndarray
    """body heave acceleration at the centre of mass, positive up [m/s^2], (n,)"""
    pitch_acc: np.ndarray
    """body pitch acceleration, positive front up [rad/s^2], (n,)"""
    corner_pos: np.ndarray
    """body corner height, positive up: z1 (zc + a sin theta), z2 (zc - b sin theta) [m], (n, 2)"""
    corner_vel: np.ndarray
    """body corner velocity, the controllers' measured output y: z1', z2' [m/s], (n, 2)"""
    corner_acc: np.ndarray
    """body corner acceleration: z1'', z2'' [m/s^2], (n, 2)"""
    deflection: np.ndarray
    """suspension deflection, positive in extension: z1 - zf, z2 - zr [m], (n, 2)"""
    deflection_rate: np.ndarray
    """suspension deflection rate: z1' - zf', z2' - zr' [m/s], (n, 2)"""
    tyre_deflection: np.ndarray
    """tyre deflection: zf - z01, zr - z02 [m], (n, 2)"""
    tyre_load: np.ndarray
    """dynamic tyre load, positive adds to the static load: kt (z01 - zf), kt (z02 - zr)
    [N], (n, 2)"""
    position: np.ndarray
    """displacement from static equilibrium: zc body heave (up), theta body pitch (front up),
    zf front wheel (up), zr rear wheel (up) [m, rad, m, m], (n, 4)"""
    velocity: np.ndarray
    """rate of the displacement: zc' heave rate, theta' pitch rate, zf' front wheel rate,
    zr' rear wheel rate [m/s, rad/s, m/s, m/s], (n, 4)"""
    force: np.ndarray
    """actuator force as applied (saturated), positive pushes the body up and the wheel down:
    u1, u2 [N], (n, 2)"""

    rows = None
    """The record rows (n, RECORD_WIDTH) the fields are views of, when made by
    ``from_record(rows, copy=False)`` (its fields must then not be reassigned); else None."""

    @property
    def pitch_rate(self) -> np.ndarray:
        """Pitch rate [rad/s], (n,)."""
        return self.velocity[:, 1]

    def measurement(self, i: int) -> Measurement:
        """Sample `i` as a controller sees it (``body/corners`` and ``suspension/deflection``)."""
        return Measurement(self.corner_pos[i], self.corner_vel[i], self.corner_acc[i],
                           self.deflection[i], self.deflection_rate[i])

    def __len__(self) -> int:
        return len(self.t)

    def slice(self, start: float | None = None, stop: float | None = None) -> 'RunData':
        """Samples with ``start <= t < stop`` [s]."""
        mask = np.ones(len(self.t), bool)
        if start is not None:
            mask &= self.t >= start - 1e-9
        if stop is not None:
            mask &= self.t < stop - 1e-9
        return RunData(**{f.name: getattr(self, f.name)[mask] for f in fields(self)})


RECORD_WIDTH = 31
"""Columns of the compiled loop's record rows: t, road (2), road_rate (2), the 16 outputs in
`halfcar_plant.model.OUTPUT_NAMES` order, position (4), velocity (4), force (2)."""

RECORD_COLUMNS = (('t', 0, None), ('road', 1, 3), ('road_rate', 3, 5), ('heave_acc', 5, None),
                   ('pitch_acc', 6, None), ('corner_pos', 7, 9), ('corner_vel', 9, 11),
                   ('corner_acc', 11, 13), ('deflection', 13, 15), ('deflection_rate', 15, 17),
                   ('tyre_deflection', 17, 19), ('tyre_load', 19, 21), ('position', 21, 25),
                   ('velocity', 25, 29), ('force', 29, 31))

REC_T, REC_ROAD, REC_OUTPUTS, REC_STATE, REC_FORCE = 0, 1, 5, 21, 29
"""First columns of the record rows' groups, as the compiled loop writes them: t, the road's
four values (heights, rates), the 16 outputs, the 8 states (position, velocity), the 2 forces."""


def _from_record(rec: np.ndarray, copy: bool = True) -> RunData:
    """A `RunData` from record rows (B, RECORD_WIDTH): compact copies, or with `copy` False
    views of `rec` (which the caller then must not reuse)."""
    take = np.ascontiguousarray if copy else (lambda a: a)
    data = RunData(**{name: take(rec[:, i] if j is None else rec[:, i:j])
                      for name, i, j in RECORD_COLUMNS})
    if not copy:
        data.rows = rec
    return data


def record_rows(block: RunData) -> np.ndarray:
    """`block` as record rows (n, RECORD_WIDTH): its own `rows`, else a new array.

    Raises ValueError when a field has the wrong shape for one vehicle.
    """
    if block.rows is not None:
        return block.rows
    t = np.asarray(block.t, dtype=float)
    n = t.shape[0] if t.ndim == 1 else -1
    rows = np.empty((max(n, 0), RECORD_WIDTH))
    for name, i, j in RECORD_COLUMNS:
        v = np.asarray(getattr(block, name), dtype=float)
        want = (n,) if j is None else (n, j - i)
        if v.shape != want:
            raise ValueError(f'BagRecorder records one vehicle: block.{name} must have shape '
                             f'{want}, not {v.shape}')
        rows[:, i if j is None else slice(i, j)] = v
    return rows


RunData.from_record = staticmethod(_from_record)


def concatenate(blocks) -> RunData:
    """Consecutive blocks as one `RunData`."""
    blocks = list(blocks)
    return RunData(**{f.name: np.concatenate([getattr(b, f.name) for b in blocks])
                      for f in fields(RunData)})


class RunBuffer:
    """Collects steps of the embedded graph in memory into a `RunData`.

    For tests and short analyses; long runs stream to a bag instead.
    """

    def __init__(self):
        self._rows = {f.name: [] for f in fields(RunData)}
        self._blocks: list[RunData] = []

    def record(self, t: float, road, road_rate, out: Outputs, x, u) -> None:
        """Append one step (same arguments as a bag recorder)."""
        r = self._rows
        r['t'].append(t)
        r['road'].append(road)
        r['road_rate'].append(road_rate)
        r['heave_acc'].append(out.heave_acc)
        r['pitch_acc'].append(out.pitch_acc)
        r['corner_pos'].append(out.corner_pos)
        r['corner_vel'].append(out.corner_vel)
        r['corner_acc'].append(out.corner_acc)
        r['deflection'].append(out.deflection)
        r['deflection_rate'].append(out.deflection_rate)
        r['tyre_deflection'].append(out.tyre_deflection)
        r['tyre_load'].append(out.tyre_load)
        r['position'].append(x[:4])
        r['velocity'].append(x[4:])
        r['force'].append(u)

    def write_block(self, block: RunData) -> None:
        """Append a block of steps (the embedded graph's sink interface)."""
        self._blocks.append(block)

    def data(self) -> RunData:
        """The collected steps as arrays; batched runs keep their trailing batch axis."""
        rows = RunData(**{k: np.array(v, dtype=float) for k, v in self._rows.items()})
        if not self._blocks:
            return rows
        return concatenate(self._blocks + ([rows] if len(rows) else []))
