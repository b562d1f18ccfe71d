"""Compare recorded runs: one table row per bag and the runs overlaid in one figure.

For runs the runner (or any recorder of the graph's topics) recorded, for instance the same
scenario with two laws::

    python -m beam_bringup.run closed_loop_one_mode --output bags/usde
    python -m beam_bringup.run closed_loop_one_mode --set controller.law=pd --output bags/pd
    python -m beam_bringup.compare bags/usde bags/pd --output bags/compare

Each row holds the closed-loop figures of :func:`beam_bringup.analysis.summarise_control`
(2 % settling time, overshoot, peak |u|, control energy, RMS tip, saturated fraction, on
the ground-truth tip where recorded), the law the controller reported in its diagnostics,
the plant's deadline misses, and the relative errors of the final online estimates where
the simulated truth was recorded. ``--output DIR`` writes ``DIR/compare.png`` (tip and
applied voltage of every run against time from its first sample) and
``DIR/compare.json``. Bags are only read (rosbags; no rclpy needed).
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
import sys
from typing import Sequence

from beam_msgs_py import contracts

from beam_bringup.analysis import load_run, RecordedRun, summarise_run

CONTROL_COLUMNS = (
    ('control_settling_time_s', 'settling 2 % [s]', 1.0, '.3f'),
    ('control_overshoot', 'overshoot [%]', 100.0, '.1f'),
    ('control_peak_command_v', 'peak abs(u) [V]', 1.0, '.1f'),
    ('control_control_energy_v2s', 'energy [V^2 s]', 1.0, '.3g'),
    ('control_rms_tip_m', 'RMS tip [mm]', 1e3, '.3f'),
    ('control_saturated_fraction', 'saturated [%]', 100.0, '.1f'),
)
"""(summary key, column heading, scale, format) of the closed-loop table."""


def controller_law(run: RecordedRun) -> str:
    """The law the controller last reported in its diagnostics ('' if none ran)."""
    for entry in reversed(run.diagnostics):
        if entry.get('_name', '').startswith('beam_control/') and 'law' in entry:
            return str(entry['law'])
    return ''


def compare_runs(paths: Sequence[Path | str], labels: Sequence[str] | None = None
                 ) -> tuple[list[dict[str, object]], list[RecordedRun]]:
    """Read every bag and summarise it; returns the rows (label, bag, law, samples and
    the :func:`~beam_bringup.analysis.summarise_run` figures) and the runs.

    Raises
    ------
    FileNotFoundError
        A bag folder does not exist.
    ValueError
        ``labels`` is not one per bag, or a bag has no measurement samples.
    """
    bags = [Path(p) for p in paths]
    if not bags:
        raise ValueError('give at least one bag')
    if labels is None:
        labels = [p.name for p in bags]
    if len(labels) != len(bags):
        raise ValueError(f'{len(labels)} labels for {len(bags)} bags')
    rows, runs = [], []
    for label, path in zip(labels, bags):
        if not path.exists():
            raise FileNotFoundError(f'no bag at {path}')
        run = load_run(path)
        summary = summarise_run(run)
        if 'error' in summary:
            raise ValueError(f"{path}: {summary['error']}")
        row: dict[str, object] = {'label': str(label), 'bag': str(path),
                                  'law': controller_law(run)}
        row.update(summary)
        rows.append(row)
        runs.append(run)
    return rows, runs


def _cell(value: object, scale: float, fmt: str) -> str:
    if not isinstance(value, (int, float)):
        return ''
    number = float(value)
    if math.isinf(number):
        return 'not settled'
    return format(number * scale, fmt)


def format_comparison(rows: Sequence[dict[str, object]]) -> str:
    """Markdown: the closed-loop table (runs with a controller) and the estimates table
    (relative errors of the final estimates, where recorded)."""
    out = []
    control = [row for row in rows if 'control_settling_time_s' in row]
    if control:
        head = ['run', 'law', 'samples'] + [title for _, title, _, _ in CONTROL_COLUMNS]
        head.append('plant misses')
        lines = ['| ' + ' | '.join(head) + ' |', '|' + '---|' * len(head)]
        for row in control:
            cells = [str(row['label']), str(row['law']) or '-',
                     str(row.get('measurement_samples', ''))]
            cells += [_cell(row.get(key), scale, fmt) for key, _, scale, fmt in CONTROL_COLUMNS]
            cells.append(str(row.get('plant_deadline_misses', '')))
            lines.append('| ' + ' | '.join(cells) + ' |')
        out.append('\n'.join(lines))
    errors = sorted({key for row in rows for key in row if key.endswith('_rel_error')})
    if errors:
        head = ['run'] + [key.removesuffix('_rel_error') + ' rel. error' for key in errors]
        lines = ['| ' + ' | '.join(head) + ' |', '|' + '---|' * len(head)]
        for row in rows:
            if any(key in row for key in errors):
                lines.append('| ' + ' | '.join(
                    [str(row['label'])] + [_cell(row.get(key), 1.0, '+.2e') for key in errors])
                    + ' |')
        out.append('\n'.join(lines))
    if not out:
        return 'no closed-loop figures or estimates in these bags'
    return '\n\n'.join(out)


def plot_comparison(runs: Sequence[RecordedRun], labels: Sequence[str], path: Path) -> Path:
    """Tip displacement (ground truth where recorded, else measured) and applied voltage of
    every run against the time since its first sample; PNG at ``path``."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 1, figsize=(10, 6.5), sharex=True, layout='constrained')
    for run, label in zip(runs, labels):
        measured = run.series[contracts.MEASUREMENT.name]
        source = run.series.get(contracts.TRUE_OUTPUT.name, measured)
        start = measured.stamps_ns[0]
        tip = source.values[:, source.names.index('tip_displacement_m')]
        axes[0].plot((source.stamps_ns - start) * 1e-9, 1e3 * tip, lw=0.8, label=label)
        volts = measured.values[:, measured.names.index('applied_voltage_v')]
        axes[1].step((measured.stamps_ns - start) * 1e-9, volts, lw=0.8, where='pre',
                     label=label)
    axes[0].set_ylabel('tip displacement [mm]')
    axes[1].set_ylabel('applied voltage [V]')
    axes[1].set_xlabel('time since the first sample [s]')
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc='upper right')
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main(argv: Sequence[str] | None = None) -> int:
    """Print the comparison of the bags; with --output, write the figure and the JSON."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('bags', nargs='+', type=Path, help='bag folders (MCAP rosbag2)')
    parser.add_argument('--labels', nargs='+', help='one name per bag (default: folder names)')
    parser.add_argument('--output', type=Path, help='folder for compare.png and compare.json')
    args = parser.parse_args(argv)
    try:
        rows, runs = compare_runs(args.bags, args.labels)
    except (FileNotFoundError, ValueError) as error:
        print(f'compare: {error}', file=sys.stderr)
        return 2
    print(format_comparison(rows))
    if args.output is not None:
        args.output.mkdir(parents=True, exist_ok=True)
        figure = plot_comparison(runs, [str(row['label']) for row in rows],
                                 args.output / 'compare.png')
        (args.output / 'compare.json').write_text(json.dumps(rows, indent=2, default=str))
        print(f'plot: {figure}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
