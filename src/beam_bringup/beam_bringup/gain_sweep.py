"""Gain sweep of the closed-loop study: every law over a grid of gains, and its summaries.

:func:`gain_sweep` runs each law of a case at every (alpha, beta), low-pass and kf of a
:class:`SweepGrid` (the grids are data in ``closed_loop_cases.yaml``);
:func:`sweep_table` prints each law's best against the best pd and at matched gains.
"""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
import math
from typing import Any, Mapping, Sequence

from beam_control.closed_loop import simulate_closed_loop
from beam_control.laws import VibrationController
from beam_control.metrics import settling_time_s
from beam_control.settings import ControllerSettings
from beam_plant.plant import PlantConfig, PlantSimulation
import numpy as np

from beam_bringup.closed_loop_cases import ClosedLoopCase, gains_label, study_data
from beam_bringup.progress import progress


@dataclass(frozen=True)
class SweepGrid:
    """What :func:`gain_sweep` runs: (alpha, beta) pairs [1/s], measurement low-pass
    cut-offs [Hz] (0 = none), kf [s] per law (None: the law has none), and the simulated
    time of each run [s]."""

    gains: tuple[tuple[float, float], ...]
    lowpass_hz: tuple[float, ...]
    filters: dict[str, tuple[float | None, ...]]
    duration_s: float = 6.0


@dataclass(frozen=True)
class SweepPoint:
    """One run of the gain sweep: a law and its gains, and how it settled."""

    law: str
    alpha: float
    beta: float
    lowpass_hz: float
    filter_time_constant_s: float | None
    settling_time_s: float
    """inf: not settled within the run, or stopped as diverging."""
    peak_command_v: float

    @property
    def gains(self) -> tuple[float, float, float]:
        """(alpha, beta, low-pass): what the laws of a matched comparison share."""
        return (self.alpha, self.beta, self.lowpass_hz)


def _settle_or_stop(plant: PlantConfig, settings: ControllerSettings,
                    duration_s: float) -> tuple[float, float]:
    """(2 % settling time of the true tip, peak |command|) of one release, run in 1 s
    chunks; a run whose tip leaves 1.5x the release or that saturates over half of a
    chunk is stopped and reported as not settled (inf)."""
    simulation = PlantSimulation(plant)
    controller = VibrationController(plant.sample_period_s, settings)
    chunk = int(round(plant.sample_rate_hz))
    total = int(round(duration_s * plant.sample_rate_hz))
    times, tips, peak = [], [], 0.0
    release = abs(plant.tip_release_m)
    done = 0
    while done < total:
        run = simulate_closed_loop(simulation, controller, min(chunk, total - done))
        done += run.time_s.size
        times.append(run.time_s)
        tips.append(run.tip_true_m)
        peak = max(peak, float(np.max(np.abs(run.command_v))))
        if (np.max(np.abs(run.tip_true_m)) > 1.5 * release
                or float(run.saturated.mean()) > 0.5):
            return math.inf, peak
    tip = np.concatenate(tips)
    return settling_time_s(np.concatenate(times), tip), peak


def _sweep_run(job: tuple[PlantConfig, ControllerSettings, float]) -> tuple[float, float]:
    return _settle_or_stop(*job)


def gain_sweep(case: ClosedLoopCase, grid: SweepGrid | None = None, jobs: int = 1,
               quiet: bool = False) -> list[SweepPoint]:
    """Every law of ``grid.filters`` at every (alpha, beta), low-pass and kf of ``grid``, on
    the plant and controller model of ``case``.

    The adaptive law keeps the Gamma and l of ``case``'s adaptive run (Ch. 6's); the others
    their defaults. ``jobs`` > 1 spreads the runs over that many processes (same results).
    The answer to "is there a gain at which a law settles 2x faster than pd": compare the
    best of each law (:func:`sweep_table`).
    """
    if grid is None:
        grid = sweep_grids()['matched']
    base = {law.settings.law: law.settings for law in case.laws}
    model = next(iter(base.values())).model
    runs = [(law, float(alpha), float(beta), float(cutoff), kf)
            for alpha, beta in grid.gains for cutoff in grid.lowpass_hz
            for law, kfs in grid.filters.items() for kf in kfs]
    work = []
    for law, alpha, beta, cutoff, kf in runs:
        settings = base.get(law, ControllerSettings(law=law, model=model)).replace(
            alpha=alpha, beta=beta, measurement_lowpass_hz=cutoff)
        if kf is not None:
            settings = settings.replace(filter_time_constant_s=kf)
        work.append((case.plant, settings, grid.duration_s))
    pool = ProcessPoolExecutor(max_workers=jobs) if jobs > 1 else None
    outcomes = pool.map(_sweep_run, work, chunksize=4) if pool else map(_sweep_run, work)
    points = []
    try:
        with progress(len(runs), f'sweep {case.name}', unit='runs', enabled=not quiet) as bar:
            for (law, alpha, beta, cutoff, kf), (settle, peak) in zip(runs, outcomes):
                points.append(SweepPoint(law, alpha, beta, cutoff, kf, settle, peak))
                bar.update(1)
    finally:
        if pool is not None:
            pool.shutdown(cancel_futures=True)
    return points


def best_points(points: Sequence[SweepPoint]) -> dict[str, SweepPoint]:
    """The fastest-settling point of each law (first on the grid among equals)."""
    best: dict[str, SweepPoint] = {}
    for point in points:
        if point.law not in best or point.settling_time_s < best[point.law].settling_time_s:
            best[point.law] = point
    return best


def matched_speedups(points: Sequence[SweepPoint], reference: str = 'pd'
                     ) -> dict[str, tuple[float, SweepPoint, SweepPoint]]:
    """Per law: the largest settling(reference) / settling(law) at the same (alpha, beta,
    low-pass) (the law's best kf there), with the two points; only where both settle."""
    reference_at = {p.gains: p for p in points
                    if p.law == reference and math.isfinite(p.settling_time_s)}
    largest: dict[str, tuple[float, SweepPoint, SweepPoint]] = {}
    for point in points:
        base = reference_at.get(point.gains)
        if (point.law == reference or base is None
                or not math.isfinite(point.settling_time_s) or point.settling_time_s == 0.0):
            continue
        ratio = base.settling_time_s / point.settling_time_s
        if point.law not in largest or ratio > largest[point.law][0]:
            largest[point.law] = (ratio, point, base)
    return largest


def _point_text(point: SweepPoint) -> str:
    return gains_label(point.alpha, point.beta, point.lowpass_hz,
                        point.filter_time_constant_s)


def jointly_faster(points: Sequence[SweepPoint], factor: float = 2.0,
                   reference: str = 'pd') -> tuple[list[tuple[float, float, float]], int]:
    """The (alpha, beta, low-pass) at which every other law (at its best kf there) settles
    at least ``factor`` times faster than ``reference``, and the number of gains at which
    all laws settle (the ones compared)."""
    fastest: dict[tuple[float, float, float], dict[str, float]] = {}
    for point in points:
        at = fastest.setdefault(point.gains, {})
        at[point.law] = min(at.get(point.law, math.inf), point.settling_time_s)
    laws = {point.law for point in points}
    settled = [gains for gains, at in fastest.items()
               if set(at) == laws and all(math.isfinite(v) and v > 0.0 for v in at.values())]
    hits = [gains for gains in settled
            if all(fastest[gains][reference] >= factor * fastest[gains][law]
                   for law in laws - {reference})]
    return hits, len(settled)


def sweep_table(name: str, points: Sequence[SweepPoint], reference: str = 'pd') -> str:
    """Markdown: each law's best settling time and gains, its speed-up over the best of
    ``reference``, and its largest speed-up over ``reference`` at matched gains."""
    best = best_points(points)
    matched = matched_speedups(points, reference)
    base = best[reference].settling_time_s
    stable = sum(math.isfinite(p.settling_time_s) for p in points)
    lines = [f'{name}: {len(points)} runs, {stable} settled within the run',
             '',
             f'| law | best settling [s] | at | peak abs(u) [V] | best / best {reference} '
             f'| {reference} at these gains | largest matched speed-up over {reference} '
             '| at |',
             '|---|---|---|---|---|---|---|---|']
    reference_at = {p.gains: p.settling_time_s for p in points if p.law == reference}
    for law, point in best.items():
        if law == reference:
            ratio_text, same_text, matched_text, where = '1', '', '', ''
        else:
            ratio_text = f'{base / point.settling_time_s:.2f}x'
            same = reference_at.get(point.gains, math.nan)
            same_text = ('not settled' if math.isinf(same) else
                         f'{same:.3f} s ({same / point.settling_time_s:.2f}x)')
            entry = matched.get(law)
            matched_text = '' if entry is None else (
                f'{entry[0]:.2f}x ({entry[2].settling_time_s:.2f} s against '
                f'{entry[1].settling_time_s:.2f} s)')
            where = '' if entry is None else _point_text(entry[1])
        lines.append(f'| {law} | {point.settling_time_s:.3f} | {_point_text(point)} | '
                     f'{point.peak_command_v:.1f} | {ratio_text} | {same_text} | '
                     f'{matched_text} | {where} |')
    hits, compared = jointly_faster(points, 2.0, reference)
    others = ' and '.join(law for law in best if law != reference)
    listed = '; '.join(gains_label(*gains) for gains in hits[:6])
    lines += ['', f'{others} both settle at least 2x faster than {reference} at '
              f'{len(hits)} of the {compared} gains where all settle'
              + (f': {listed}' + (' ...' if len(hits) > 6 else '') if hits else '')]
    return '\n'.join(lines)


def _grid(entry: Mapping[str, Any]) -> SweepGrid:
    return SweepGrid(
        gains=tuple((float(alpha), float(beta)) for alpha in entry['alpha']
                    for beta in entry['beta']),
        lowpass_hz=tuple(float(cutoff) for cutoff in entry['lowpass_hz']),
        filters={law: tuple(None if kf is None else float(kf) for kf in kfs)
                 for law, kfs in entry['filters'].items()},
        duration_s=float(entry['duration_s']))


def sweep_grids() -> dict[str, SweepGrid]:
    """The grids of ``closed_loop_cases.yaml`` by name ('matched', 'thesis_one_mode')."""
    return {name: _grid(entry) for name, entry in study_data()['sweep_grids'].items()}


def default_sweeps() -> dict[str, SweepGrid]:
    """The cases ``--sweep`` runs by default, and their grids."""
    grids = sweep_grids()
    return {case: grids[grid] for case, grid in study_data()['sweeps'].items()}
