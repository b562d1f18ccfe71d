"""Closed-loop study: every law on the thesis's plants, offline, with a table and a plot.

The tip is released from 0.01 m and each law of a case runs through
:func:`beam_control.closed_loop.simulate_closed_loop` (the code the controller node runs).
The cases are data, ``closed_loop_cases.yaml`` (:mod:`beam_bringup.closed_loop_cases`);
:func:`closed_loop_report` is what the command prints. The cases and findings are
described in docs/control-design.md.

Usage: ``python -m beam_bringup.closed_loop_study [--case NAME ...] [--list] [--output DIR]
[--models] [--spillover] [--sweep [--jobs N]]``.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
import json
import math
import os
from pathlib import Path
import sys
from typing import Any, Sequence

from beam_control.closed_loop import ClosedLoopRun, simulate_closed_loop
from beam_control.laws import VibrationController
from beam_control.metrics import summarise_closed_loop
from beam_control.spillover import spillover_table, thesis_two_mode_table
from beam_plant.plant import build_model, PlantSimulation

from beam_bringup.closed_loop_cases import ClosedLoopCase, default_cases, study_data
from beam_bringup.gain_sweep import default_sweeps, gain_sweep, sweep_grids, sweep_table
from beam_bringup.progress import progress


@dataclass
class CaseResult:
    """The figures of each law of a case, and the runs behind them."""

    case: ClosedLoopCase
    figures: dict[str, dict[str, float]] = field(default_factory=dict)
    runs: dict[str, ClosedLoopRun] = field(default_factory=dict)


def run_case(case: ClosedLoopCase, quiet: bool = False) -> CaseResult:
    """Every law of ``case`` from the release; figures on the true (noise-free) tip."""
    result = CaseResult(case)
    samples = int(round(case.duration_s * case.plant.sample_rate_hz))
    for law in case.laws:
        with progress(samples, f'{case.name} / {law.label}', unit='samples',
                      enabled=not quiet) as bar:
            run = simulate_closed_loop(
                PlantSimulation(case.plant),
                VibrationController(1.0 / case.plant.sample_rate_hz, law.settings), samples,
                progress=lambda done, _total: bar.update_to(done))
        figures = summarise_closed_loop(run.time_s, run.tip_true_m, run.command_v)
        limits = law.settings.limits
        figures['within_limits'] = float(
            bool((run.command_v >= limits.voltage_min_v).all()
                 and (run.command_v <= limits.voltage_max_v).all()))
        figures['saturated_fraction'] = float(run.saturated.mean())
        figures['final_parameters'] = [float(v) for v in run.parameters[-1]]  # type: ignore
        result.figures[law.label] = figures
        result.runs[law.label] = run
    return result


def format_table(results: Sequence[CaseResult]) -> str:
    """A markdown table of every case and law."""
    lines = ['| case | law | settling 2 % [s] | overshoot [%] | peak abs(u) [V] | '
             'energy [V^2 s] | RMS tip [mm] | saturated [%] | thesis |',
             '|---|---|---|---|---|---|---|---|---|']
    for result in results:
        for label, figures in result.figures.items():
            settle = figures['settling_time_s']
            settle_text = ('not settled' if math.isinf(settle) else f'{settle:.3f}')
            thesis = next(law.thesis for law in result.case.laws if law.label == label)
            lines.append(
                f'| {result.case.name} | {label} | {settle_text} | '
                f"{100 * figures['overshoot']:.1f} | {figures['peak_command_v']:.1f} | "
                f"{figures['control_energy_v2s']:.3g} | {1e3 * figures['rms_tip_m']:.3f} | "
                f"{100 * figures['saturated_fraction']:.1f} | {thesis} |")
    return '\n'.join(lines)


def speed_ratios(result: CaseResult, reference: str, labels: Sequence[str]
                 ) -> dict[str, float]:
    """settling(reference) / settling(label): how many times faster each law settles."""
    base = result.figures[reference]['settling_time_s']
    ratios = {}
    for label in labels:
        settle = result.figures[label]['settling_time_s']
        ratios[label] = (math.inf if settle == 0.0 else base / settle) if math.isfinite(
            settle) else 0.0
    return ratios


def run_study(names: Sequence[str] | None = None, quiet: bool = False) -> list[CaseResult]:
    """:func:`run_case` for the named cases in that order (default: all, in file order)."""
    cases = default_cases()
    return [run_case(cases[name], quiet=quiet) for name in (names or list(cases))]


def speedup_lines(result: CaseResult) -> list[str]:
    """The case's "settling speed-up over ..." lines (its ``speedups`` in the data)."""
    labels = {law.key: law.label for law in result.case.laws}
    lines = []
    for line in result.case.speedups:
        parts = []
        for key, reference, note in line.entries:
            ratio = speed_ratios(result, labels[reference], [labels[key]])[labels[key]]
            parts.append(f'{key} {ratio:.2f}x' + (f' ({note})' if note else ''))
        lines.append(f'{result.case.name}: settling speed-up over {line.title}: '
                     + ', '.join(parts))
    return lines


def closed_loop_report(results: Sequence[CaseResult]) -> str:
    """What the study prints: :func:`format_table` and every case's speed-up lines."""
    lines = [format_table(results)]
    for result in results:
        lines += speedup_lines(result)
    return '\n'.join(lines)


def adaptive_estimates(results: Sequence[CaseResult]) -> dict[str, tuple[float, float]]:
    """Final Theta_hat = (Theta1 [1/s^2], Theta2 [1/s]) of each adaptive run, by
    'case / label'."""
    estimates = {}
    for result in results:
        for law in result.case.laws:
            if law.settings.law == 'adaptive' and law.label in result.figures:
                final: Sequence[float] = result.figures[law.label]['final_parameters']  # type: ignore
                estimates[f'{result.case.name} / {law.label}'] = (float(final[0]),
                                                                  float(final[1]))
    return estimates


def _spillover_spec() -> tuple[dict[str, Any], list[tuple[float, float]]]:
    spec = study_data()['spillover']
    return spec, [(float(alpha), float(beta)) for alpha, beta in spec['gains']]


def case_spillover_table(cases: dict[str, ClosedLoopCase] | None = None) -> str:
    """The pd loop's spectral radius on the case of the data's ``spillover`` entry."""
    spec, gains = _spillover_spec()
    case = (cases or default_cases())[spec['case']]
    lowpass = [float(cutoff) for cutoff in spec['lowpass_hz']]
    return spillover_table(build_model(case.plant), case.plant.sample_period_s,
                           case.laws[0].settings.model, gains, lowpass)


def thesis_spillover_table() -> str:
    """The thesis's two-mode model (2.112) under pd at the first gains of the entry."""
    spec, gains = _spillover_spec()
    return thesis_two_mode_table(gains[:int(spec['two_mode_gains'])])


def spillover_report(cases: dict[str, ClosedLoopCase] | None = None) -> str:
    """What ``--spillover`` prints: :func:`case_spillover_table`, then
    :func:`thesis_spillover_table`."""
    return '\n'.join([
        case_spillover_table(cases),
        '\nThe thesis two-mode model (2.112), x1 = y / -2, continuous time:\n',
        thesis_spillover_table()])


def main(argv: Sequence[str] | None = None) -> int:
    """Run the study and print the table (or the case list, models, spillover or sweep)."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    cases = default_cases()
    parser.add_argument('--case', '--cases', dest='cases', nargs='+', choices=list(cases),
                        metavar='NAME', help='cases to run (default: all; --list names them)')
    parser.add_argument('--list', action='store_true', help='print the case names and stop')
    parser.add_argument('--output', type=Path, default=None,
                        help='folder for closed_loop.png and closed_loop.json (with --sweep: '
                        'sweep_CASE.png)')
    parser.add_argument('--models', action='store_true',
                        help="print each case's controller model and stop")
    parser.add_argument('--spillover', action='store_true',
                        help="print the pd loop's spectral radius on the FD K = 10 beam and "
                        'stop')
    parser.add_argument('--sweep', action='store_true',
                        help='run pd, usde and adaptive over a grid of gains on the FD K = 10 '
                        "cases (or --case), print each law's best and stop (about 5 min)")
    parser.add_argument('--jobs', type=int, default=os.cpu_count() or 1,
                        help='processes for --sweep (default: one per CPU)')
    parser.add_argument('--quiet', action='store_true')
    args = parser.parse_args(argv)
    if args.jobs < 1:
        parser.error(f'--jobs must be >= 1, got {args.jobs}')
    names = args.cases or list(cases)
    if args.list:
        for name, case in cases.items():
            print(f'{name}: {case.description}')
        return 0
    if args.sweep:
        sweeps = default_sweeps()
        for name in args.cases or list(sweeps):
            points = gain_sweep(cases[name], sweeps.get(name, sweep_grids()['matched']),
                                jobs=args.jobs, quiet=args.quiet)
            print(sweep_table(name, points) + '\n')
            if args.output is not None:
                from beam_bringup.study_plots import plot_sweep

                args.output.mkdir(parents=True, exist_ok=True)
                print(f"plot: {plot_sweep(name, points, args.output / f'sweep_{name}.png')}")
        return 0
    if args.spillover:
        print(spillover_report(cases))
        return 0
    if args.models:
        for name in names:
            model = cases[name].laws[0].settings.model
            print(f'{name}: k1 = {model.stiffness:.6g} 1/s^2, c1 = {model.damping:.6g} 1/s, '
                  f'b1 = {model.input_gain:.6g} m/(s^2 V)')
        return 0
    results = run_study(names, quiet=args.quiet)
    print(closed_loop_report(results))
    if args.output is not None:
        from beam_bringup.study_plots import plot_results

        args.output.mkdir(parents=True, exist_ok=True)
        plot = plot_results(results, args.output / 'closed_loop.png')
        (args.output / 'closed_loop.json').write_text(json.dumps(
            {r.case.name: r.figures for r in results}, indent=2, default=str))
        print(f'plot: {plot}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
