"""Figures of the closed-loop study: tip and command of every run, and the gain sweep."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence, TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from beam_bringup.closed_loop_study import CaseResult
    from beam_bringup.gain_sweep import SweepPoint


def plot_sweep(name: str, points: Sequence['SweepPoint'], path: Path) -> Path:
    """One panel per law: its fastest settling time at each (alpha, beta) over the swept
    low-pass cut-offs and kf, as a colour map (blank where no run settled)."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    laws = list(dict.fromkeys(point.law for point in points))
    alphas = sorted({point.alpha for point in points})
    betas = sorted({point.beta for point in points})
    grids = {law: np.full((len(betas), len(alphas)), np.nan) for law in laws}
    for point in points:
        if math.isfinite(point.settling_time_s):
            cell = (betas.index(point.beta), alphas.index(point.alpha))
            grid = grids[point.law]
            grid[cell] = np.fmin(grid[cell], point.settling_time_s)
    finite = [value for grid in grids.values() for value in grid[np.isfinite(grid)]]
    top = max(finite) if finite else 1.0
    fig, axes = plt.subplots(1, len(laws), figsize=(4.4 * len(laws), 3.8), squeeze=False,
                             layout='constrained')
    for ax, law in zip(axes[0], laws):
        image = ax.imshow(grids[law], origin='lower', cmap='viridis_r', vmin=0.0, vmax=top,
                          aspect='auto')
        for (row, col), value in np.ndenumerate(grids[law]):
            if np.isfinite(value):
                ax.text(col, row, f'{value:.2f}', ha='center', va='center', fontsize=7,
                        color='black' if value < 0.5 * top else 'white')
        ax.set_xticks(range(len(alphas)), [f'{a:g}' for a in alphas])
        ax.set_yticks(range(len(betas)), [f'{b:g}' for b in betas])
        ax.set_xlabel('alpha [1/s]')
        ax.set_ylabel('beta [1/s]')
        ax.set_title(f'{name}: {law}')
    fig.colorbar(image, ax=axes[0].tolist(), label='fastest 2 % settling [s] (blank: none)')
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_results(results: Sequence['CaseResult'], path: Path) -> Path:
    """Tip displacement and command of every law, one row per case."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(results), 2, figsize=(12, 3.0 * len(results)),
                             squeeze=False)
    for row, result in enumerate(results):
        for label, run in result.runs.items():
            axes[row][0].plot(run.time_s, 1e3 * run.tip_true_m, lw=0.8, label=label)
            axes[row][1].plot(run.time_s, run.command_v, lw=0.8, label=label)
        axes[row][0].set_ylabel(f'{result.case.name}\ntip [mm]')
        axes[row][1].set_ylabel('command [V]')
        axes[row][0].set_ylim(-15, 15)
        axes[row][0].legend(fontsize=7, loc='upper right')
        for ax in axes[row]:
            ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel('t [s]')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
