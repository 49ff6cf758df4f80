"""`ToneFit`: the amplitude of a sinusoid of known frequency in a run's signals, streaming.

The frequency-response cases of the suite drive the car with a sine road of frequency f;
from t0 on (the steady state) each signal x is fitted in the least-squares sense by
``x(t) ~ p sin(wt) + q cos(wt) + r`` (w = 2 pi f), whose amplitude is ``sqrt(p^2 + q^2)``.
The normal equations need only sums over the samples (3 x 3 and 3 per signal), so the fit
streams block by block in flat memory; over whole periods it is the single DFT bin at f,
and unlike that bin it is exact for a pure tone over any window (docs/suite.md).
"""

from __future__ import annotations

import math

import numpy as np

from halfcar_plant.rundata import RunData

TONE_SIGNALS = (
    ('road', 'm', lambda b: b.road[:, 0]),
    ('heave_acc', 'mps2', lambda b: b.heave_acc),
    ('pitch_acc', 'radps2', lambda b: b.pitch_acc),
    ('deflection_front', 'm', lambda b: b.deflection[:, 0]),
    ('deflection_rear', 'm', lambda b: b.deflection[:, 1]),
    ('tyre_load_front', 'n', lambda b: b.tyre_load[:, 0]),
    ('tyre_load_rear', 'n', lambda b: b.tyre_load[:, 1]),
)
"""(name, unit, pick): the signals fitted; 'road' is the front wheel's road height, the input."""


class ToneFit:
    """A sink (``write_block``) fitting the tone of `frequency` [Hz] from `t0` [s] on."""

    keeps_blocks = False
    """no view of a block is kept (`graph.keeps_no_blocks`)"""

    def __init__(self, frequency: float, t0: float):
        self.w = 2.0 * math.pi * float(frequency)
        self.t0 = float(t0)
        self.gram = np.zeros((3, 3))
        self.rhs = np.zeros((3, len(TONE_SIGNALS)))

    def write_block(self, block: RunData) -> None:
        keep = block.t >= self.t0 - 1e-9
        if not keep.any():
            return
        t = block.t[keep]
        basis = np.stack([np.sin(self.w * t), np.cos(self.w * t), np.ones_like(t)])
        self.gram += basis @ basis.T
        values = np.stack([pick(block)[keep] for _, _, pick in TONE_SIGNALS], axis=1)
        self.rhs += basis @ values

    def amplitudes(self) -> dict[str, float]:
        """Amplitude of the tone in each signal (nan before any sample of the window)."""
        if self.gram[2, 2] < 3:
            return {name: math.nan for name, _, _ in TONE_SIGNALS}
        coef = np.linalg.solve(self.gram, self.rhs)
        amp = np.hypot(coef[0], coef[1])
        return {name: float(a) for (name, _, _), a in zip(TONE_SIGNALS, amp)}

    def result(self) -> dict[str, float]:
        """The gains ``fr_<signal>_per_m`` (amplitude / road amplitude) and the road amplitude."""
        amp = self.amplitudes()
        road = amp.pop('road')
        out = {'fr_frequency_hz': self.w / (2.0 * math.pi), 'fr_road_amplitude_m': road}
        for name, unit, _ in TONE_SIGNALS[1:]:
            out[f'fr_{name}_{unit}_per_m'] = amp[name] / road if road > 0 else math.nan
        return out
