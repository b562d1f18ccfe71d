"""Figures of a recorded run (matplotlib, no display needed)."""

from __future__ import annotations

from pathlib import Path

from beam_msgs_py import contracts
import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from beam_bringup.analysis import RecordedRun  # noqa: E402


def plot_run(run: RecordedRun, path: Path) -> Path:
    """Tip displacement (measured and true), gauge strain, applied voltage, and the tip
    amplitude spectrum of a run; saved as PNG at ``path``."""
    meas = run.series.get(contracts.MEASUREMENT.name)
    if meas is None or meas.stamps_ns.size < 2:
        raise ValueError(f'{run.path}: no measurement samples to plot')
    true = run.series.get(contracts.TRUE_OUTPUT.name)
    t = (meas.stamps_ns - meas.stamps_ns[0]) * 1e-9
    fig, axes = plt.subplots(4, 1, figsize=(9, 10), constrained_layout=True)
    tip = meas.values[:, meas.names.index('tip_displacement_m')]
    axes[0].plot(t, 1e3 * tip, lw=0.8, label='measured')
    if true is not None:
        axes[0].plot((true.stamps_ns - meas.stamps_ns[0]) * 1e-9, 1e3 * true.values[:, 0],
                     lw=0.8, ls='--', label='true')
    axes[0].set_ylabel('tip displacement [mm]')
    axes[0].legend(loc='upper right')
    axes[1].plot(t, 1e6 * meas.values[:, meas.names.index('strain')], lw=0.8)
    axes[1].set_ylabel('gauge strain [µm/m]')
    axes[2].step(t, meas.values[:, meas.names.index('applied_voltage_v')], lw=0.8,
                 where='pre')
    axes[2].set_ylabel('applied voltage [V]')
    axes[2].set_xlabel('time [s]')
    period = float(np.median(np.diff(t)))
    spectrum = np.abs(np.fft.rfft((tip - tip.mean()) * np.hanning(tip.size)))
    omega = 2 * np.pi * np.fft.rfftfreq(tip.size, period)
    axes[3].semilogy(omega[1:], spectrum[1:] + 1e-300, lw=0.8)
    if run.modal is not None:
        for w in run.modal[0]:
            if w < omega[-1]:
                axes[3].axvline(w, color='k', lw=0.5, ls=':')
    axes[3].set_xlim(0, min(omega[-1], 1.2 * max(run.modal[0][:3])) if run.modal is not None
                     and run.modal[0].size else omega[-1])
    axes[3].set_xlabel('angular frequency [rad/s] (dotted: model ω_i)')
    axes[3].set_ylabel('|FFT| of tip')
    fig.suptitle(f'{run.path.name}')
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
