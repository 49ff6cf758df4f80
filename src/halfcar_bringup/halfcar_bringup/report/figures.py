"""Figures in the manner of the paper's Figures 3-14, as PNG files.

One figure per signal and road, every controller overlaid, limits drawn:
body accelerations (Figs. 3-4, 8-9), suspension deflections (5, 10), dynamic
tyre-load ratios (6, 11), actuator forces (7, 12), and for the random road
the FFT modulus of the accelerations (13-14).
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping

import numpy as np

from halfcar_plant.model import VehicleParams

from halfcar_plant.rundata import RunData

STYLE = {
    'passive': dict(color='0.45', lw=1.2, ls='--'),
    'pid': dict(color='tab:blue', lw=1.0),
    'ipid': dict(color='tab:green', lw=1.0),
    'mfaflc': dict(color='tab:red', lw=1.4),
    'skyhook': dict(color='tab:purple', lw=1.0),
    'groundhook': dict(color='tab:brown', lw=1.0),
    'hybrid': dict(color='tab:pink', lw=1.0),
    'lqr': dict(color='black', lw=1.0, ls=':'),
    'lqg': dict(color='tab:olive', lw=1.0),
    'hinf': dict(color='tab:cyan', lw=1.0),
    'mpc': dict(color='tab:orange', lw=1.2),
    'policy': dict(color='goldenrod', lw=1.0, ls='-.'),
}
LABEL = {'passive': 'passive', 'pid': 'PID', 'ipid': 'iPID', 'mfaflc': 'MFAFLC',
         'skyhook': 'skyhook', 'groundhook': 'groundhook', 'hybrid': 'hybrid', 'lqr': 'LQR',
         'lqg': 'LQG', 'hinf': 'H∞', 'mpc': 'preview MPC', 'policy': 'policy'}


def _pyplot():
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    return plt


def _style(name):
    return STYLE.get(name, dict(lw=1.0))


def amplitude_spectrum(signal: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """One-sided FFT modulus of `signal` (mean removed); a sine of amplitude A reads A."""
    x = np.asarray(signal, float) - np.mean(signal)
    spec = np.abs(np.fft.rfft(x)) * 2.0 / len(x)
    return np.fft.rfftfreq(len(x), dt), spec


def _legend(ax, n: int) -> None:
    """The controllers' legend: one row inside the axes for the paper's four, a column beside
    them for more (twelve in one row would run off the figure)."""
    if n <= 4:
        ax.legend(ncol=n, fontsize=8, loc='upper right')
    else:
        ax.legend(fontsize=7, loc='center left', bbox_to_anchor=(1.01, 0.5), frameon=False)


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    _pyplot().close(fig)
    return path


def time_figure(runs: Mapping[str, RunData], road: str, title: str, ylabel: str, pick,
                path: Path, limit=None) -> Path:
    """One signal against time, every controller overlaid; `pick(run)` returns (n,) values."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 3.6))
    for name, run in runs.items():
        ax.plot(run.t, pick(run), label=LABEL.get(name, name), **_style(name))
    if limit is not None:
        for s in (-1, 1):
            ax.axhline(s * limit, color='k', lw=0.8, ls=':')
    ax.set(title=f'{title} ({road} road)', xlabel='time [s]', ylabel=ylabel)
    ax.grid(alpha=0.3)
    _legend(ax, len(runs))
    return _save(fig, path)


def pair_figure(runs: Mapping[str, RunData], road: str, title: str, ylabel: str, pick,
                path: Path, limit=None) -> Path:
    """Front and rear of a pair signal in two panels; `pick(run)` returns (n, 2)."""
    plt = _pyplot()
    fig, axes = plt.subplots(2, 1, figsize=(8, 5.2), sharex=True)
    for j, (ax, corner) in enumerate(zip(axes, ('front', 'rear'))):
        for name, run in runs.items():
            ax.plot(run.t, pick(run)[:, j], label=LABEL.get(name, name), **_style(name))
        if limit is not None:
            for s in (-1, 1):
                ax.axhline(s * limit, color='k', lw=0.8, ls=':')
        ax.set(ylabel=f'{corner}: {ylabel}')
        ax.grid(alpha=0.3)
    axes[0].set_title(f'{title} ({road} road)')
    _legend(axes[0], len(runs))
    axes[1].set_xlabel('time [s]')
    return _save(fig, path)


def spectrum_figure(runs: Mapping[str, RunData], road: str, title: str, ylabel: str, pick,
                    path: Path, fmax: float = 10.0) -> Path:
    """FFT modulus of a signal, every controller overlaid (Figs. 13-14)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 3.6))
    for name, run in runs.items():
        f, a = amplitude_spectrum(pick(run), run.t[1] - run.t[0])
        keep = f <= fmax
        ax.plot(f[keep], a[keep], label=LABEL.get(name, name), **_style(name))
    ax.axvspan(0.5, 2.0, color='tab:orange', alpha=0.08, lw=0)
    ax.set(title=f'{title} ({road} road)', xlabel='frequency [Hz]', ylabel=ylabel)
    ax.grid(alpha=0.3)
    _legend(ax, len(runs))
    return _save(fig, path)


def road_figures(runs: Mapping[str, RunData], road: str, vehicle: VehicleParams,
                 out: Path) -> list[Path]:
    """Every figure of one road; returns the files written."""
    out.mkdir(parents=True, exist_ok=True)
    static = np.asarray(vehicle.static_tyre_load, float)
    lim_u = float(vehicle.force_limit)
    paths = [
        time_figure(runs, road, 'Vertical body acceleration', r'$\ddot z_c$ [m/s$^2$]',
                    lambda r: r.heave_acc, out / f'{road}_heave_acc.png'),
        time_figure(runs, road, 'Angular body acceleration', r'$\ddot\theta$ [rad/s$^2$]',
                    lambda r: r.pitch_acc, out / f'{road}_pitch_acc.png'),
        time_figure(runs, road, 'Pitch rate', r'$\dot\theta$ [deg/s]',
                    lambda r: np.degrees(r.pitch_rate), out / f'{road}_pitch_rate.png'),
        pair_figure(runs, road, 'Suspension deflections', 'deflection [m]',
                    lambda r: r.deflection, out / f'{road}_deflection.png',
                    limit=float(vehicle.deflection_limit)),
        pair_figure(runs, road, 'Dynamic tyre load ratios', r'$F_{dyn}/F_{stat}$',
                    lambda r: r.tyre_load / static, out / f'{road}_tyre_load_ratio.png', limit=1.0),
        pair_figure(runs, road, 'Actuator forces', 'u [N]', lambda r: r.force,
                    out / f'{road}_force.png', limit=lim_u),
    ]
    if road == 'random':
        paths += [
            spectrum_figure(runs, road, 'FFT of the vertical body acceleration',
                            r'|FFT($\ddot z_c$)| [m/s$^2$]', lambda r: r.heave_acc,
                            out / f'{road}_heave_acc_fft.png'),
            spectrum_figure(runs, road, 'FFT of the angular body acceleration',
                            r'|FFT($\ddot\theta$)| [rad/s$^2$]', lambda r: r.pitch_acc,
                            out / f'{road}_pitch_acc_fft.png'),
        ]
    return paths
