"""Closed-loop acceptance: every law from a 0.01 m release on the thesis's plants.

Runs :mod:`beam_bringup.closed_loop_study` (offline, the code the controller node runs).
Its table (settling time (2 %), overshoot, peak |u|, control energy and RMS tip of each
run, with the thesis's figures beside them) is ``closed_loop_study.closed_loop_report``.
"""

from __future__ import annotations

import math

import pytest

from beam_bringup.closed_loop_cases import default_cases
from beam_bringup.closed_loop_study import run_case, speed_ratios


@pytest.fixture(scope='module')
def results() -> dict:
    cases = default_cases()
    return {name: run_case(case, quiet=True) for name, case in cases.items()}


def test_no_run_ever_leaves_the_voltage_limits(results: dict) -> None:
    for result in results.values():
        for label, figures in result.figures.items():
            assert figures['within_limits'] == 1.0, (result.case.name, label)
            limits = next(law.settings.limits for law in result.case.laws if law.label == label)
            run = result.runs[label]
            assert run.command_v.max() <= limits.voltage_max_v
            assert run.command_v.min() >= limits.voltage_min_v


def test_fd10_pd_settles_at_least_twice_as_fast_as_no_control(results: dict) -> None:
    fd = results['fd10']
    ratio = speed_ratios(fd, 'none', ['pd'])['pd']
    assert ratio >= 2.0


def test_fd10_usde_and_adaptive_against_pd_reported(results: dict) -> None:
    """Reported, not asserted: on this plant USDE and adaptive do not settle 2x faster than
    PD (the issue's target); docs/control-design.md explains why (same closed-loop poles,
    spillover-limited gains). What is asserted: both are stable and settle well inside the run."""
    fd = results['fd10']
    ratios = speed_ratios(fd, 'pd', ['usde', 'adaptive'])
    for label in ('usde', 'adaptive'):
        assert fd.figures[label]['settling_time_s'] < 2.0
    thesis = results['fd10_thesis_model']
    ratios = speed_ratios(thesis, 'pd', ['usde', 'adaptive'])
    # The model error the compensation is there for: USDE gains on PD, adaptive does not
    # lose (its Theta_hat moves off the model), and all three stay well inside the run.
    assert ratios['usde'] > 1.2 and ratios['adaptive'] >= 1.0
    for figures in thesis.figures.values():
        assert figures['settling_time_s'] < 2.0


def test_fd10_thesis_gains_are_unstable_on_the_twenty_state_beam(results: dict) -> None:
    """The spillover finding: with the thesis's gains every model-based law drives mode 2
    of the FD beam unstable and ends up saturated most of the time."""
    for label, figures in results['fd10_thesis_gains'].figures.items():
        assert math.isinf(figures['settling_time_s']), label
        assert figures['saturated_fraction'] > 0.5, label


def test_one_mode_usde_rejects_the_disturbance_pd_does_not(results: dict) -> None:
    one = results['one_mode']
    assert one.figures['usde']['settling_time_s'] < 0.3
    assert one.figures['usde_eso']['settling_time_s'] < 0.5
    assert math.isinf(one.figures['pd']['settling_time_s'])
    assert one.figures['usde']['rms_tip_m'] < 0.5 * one.figures['pd']['rms_tip_m']


def test_one_mode_ch6_adaptive_learns_the_plant(results: dict) -> None:
    ch6 = results['one_mode_ch6']
    stiffness, damping = ch6.figures['adaptive']['final_parameters']
    assert abs(stiffness / 1532.98 - 1) < 0.05
    assert ch6.figures['adaptive']['settling_time_s'] <= ch6.figures['pd (Ch. 6 gains)'][
        'settling_time_s']


def test_submerged_usde_run_is_stable_within_the_limits(results: dict) -> None:
    sub = results['submerged']
    usde = sub.figures['usde']
    assert usde['settling_time_s'] < 5.0
    assert usde['within_limits'] == 1.0


def test_spillover_spectral_radius_explains_the_fd10_runs() -> None:
    """The linear sampled loop (exact plant, Euler velocity, low-pass) is unstable at the
    thesis gains and stable at the fd10 gains, as the simulations find."""
    from beam_control.spillover import pd_loop_spectral_radius
    from beam_plant.plant import build_model

    case = default_cases()['fd10']
    pd = next(law.settings for law in case.laws if law.label == 'pd')
    thesis = pd.replace(alpha=20.0, beta=100.0, measurement_lowpass_hz=0.0)
    no_filter = pd.replace(measurement_lowpass_hz=0.0)
    model, period = build_model(case.plant), case.plant.sample_period_s
    radii = {name: pd_loop_spectral_radius(model, period, settings) for name, settings in (
        ('thesis gains', thesis), ('fd10 gains', pd), ('fd10 gains, no low-pass', no_filter))}
    assert radii['thesis gains'] > 1.1
    assert radii['fd10 gains'] < 0.995
    assert radii['fd10 gains, no low-pass'] > 1.0
    # the analysis agrees with the nonlinear (clipped) run: the slowest decay rate predicts
    # the 2 % settling time within a factor of two
    decay = -math.log(radii['fd10 gains']) * case.plant.sample_rate_hz
    settled = run_case(case, quiet=True).figures['pd']['settling_time_s']
    assert 0.5 < settled * decay / math.log(50.0) < 2.0


def _fd10_law(result, law: str) -> dict:
    return next(figures for label, figures in result.figures.items()
                if label.split(' ')[0] == law)


def test_gain_sweep_runs_are_the_study_runs(results: dict, tmp_path) -> None:
    """A sweep point (run in 1 s chunks) settles exactly where the study's run of the same
    law and gains does; a diverging point is stopped and reported as not settled."""
    from beam_bringup.gain_sweep import gain_sweep, SweepGrid
    from beam_bringup.study_plots import plot_sweep

    case = default_cases()['fd10']
    grid = SweepGrid(gains=((5.0, 20.0),), lowpass_hz=(15.0,),
                     filters={'pd': (None,), 'usde': (0.1,), 'adaptive': (0.03,)},
                     duration_s=case.duration_s)
    points = gain_sweep(case, grid, quiet=True)
    for point in points:
        figures = results['fd10'].figures[point.law]
        assert point.settling_time_s == figures['settling_time_s'], point
        assert point.peak_command_v == figures['peak_command_v'], point
    diverging = gain_sweep(case, SweepGrid(gains=((20.0, 100.0),), lowpass_hz=(0.0,),
                                           filters={'pd': (None,)}), quiet=True)
    assert math.isinf(diverging[0].settling_time_s)
    assert diverging[0].peak_command_v == 250.0
    plot = plot_sweep('fd10', points + diverging, tmp_path / 'sweep.png')
    assert plot.stat().st_size > 10_000


def test_sweep_summaries_pick_the_best_and_match_gains() -> None:
    from beam_bringup.gain_sweep import (
        best_points,
        jointly_faster,
        matched_speedups,
        sweep_table,
        SweepPoint,
    )

    points = [
        SweepPoint('pd', 5.0, 20.0, 15.0, None, 0.8, 48.0),
        SweepPoint('pd', 10.0, 10.0, 15.0, None, 0.6, 47.0),
        SweepPoint('pd', 20.0, 100.0, 15.0, None, math.inf, 250.0),
        SweepPoint('usde', 5.0, 20.0, 15.0, 0.1, 0.2, 50.0),
        SweepPoint('usde', 5.0, 20.0, 15.0, 0.03, 0.5, 50.0),
        SweepPoint('usde', 10.0, 10.0, 15.0, 0.1, 0.4, 50.0),
        SweepPoint('usde', 20.0, 100.0, 15.0, 0.1, 0.1, 50.0),
    ]
    best = best_points(points)
    assert best['pd'] is points[1] and best['usde'] is points[6]
    ratio, law_point, pd_point = matched_speedups(points)['usde']
    # (20, 100) is not compared: pd does not settle there
    assert (ratio, law_point, pd_point) == (0.8 / 0.2, points[3], points[0])
    table = sweep_table('toy', points)
    assert '7 runs, 6 settled' in table
    assert ('| usde | 0.100 | alpha 20, beta 100, 15 Hz, kf 0.1 | 50.0 | 6.00x | not settled '
            '| 4.00x') in table
    # (5, 20): 0.8 / 0.2 = 4x; (10, 10): 0.6 / 0.4 = 1.5x; (20, 100): pd does not settle
    assert jointly_faster(points) == ([(5.0, 20.0, 15.0)], 2)
    assert 'usde both settle at least 2x faster than pd at 1 of the 2 gains' in table


@pytest.mark.slow
def test_gain_sweep_best_against_best() -> None:
    """The issue's FD K = 10 target searched for over alpha, beta, low-pass and kf (the
    sweep tables of docs/control-design.md): the best of each law against the best of pd,
    and the largest speed-up over pd at matched gains. With a controller model of the right
    input gain no law gains on pd (and adaptive not even at matched gains); with the
    thesis's (2.110) model adaptive settles over twice as fast as pd at its best and USDE
    does not. Also checks that ``fd10_tuned`` runs each law at the sweep's best gains."""
    import os

    from beam_bringup.closed_loop_cases import tuned_gains
    from beam_bringup.gain_sweep import (
        best_points,
        default_sweeps,
        gain_sweep,
        matched_speedups,
    )

    cases = default_cases()
    for name, grid in default_sweeps().items():
        points = gain_sweep(cases[name], grid, jobs=os.cpu_count() or 1, quiet=True)
        best = best_points(points)
        speedup = {law: best['pd'].settling_time_s / best[law].settling_time_s
                   for law in ('usde', 'adaptive')}
        matched = matched_speedups(points)
        if name == 'fd10_thesis_one_mode':
            assert speedup['adaptive'] > 2.0 and speedup['usde'] < 2.0
            _assert_tuned_gains(best, tuned_gains('thesis_one_mode_tuned'))
            continue
        assert max(speedup.values()) < 1.1, name
        assert matched['adaptive'][0] < 1.5, name
        if name == 'fd10':
            _assert_tuned_gains(best, tuned_gains('fd10_tuned'))


def _assert_tuned_gains(best: dict, tuned: dict) -> None:
    for law, gains in tuned.items():
        point = best[law]
        assert (point.alpha, point.beta, point.lowpass_hz) == (
            gains['alpha'], gains['beta'], gains['measurement_lowpass_hz']), law
        assert point.filter_time_constant_s == gains.get('filter_time_constant_s'), law


def test_fd10_thesis_one_mode_adaptive_settles_over_twice_as_fast_as_pd(results: dict) -> None:
    """Ch. 5 and Ch. 6 as printed on the FD K = 10 beam: the (2.110) model (b1 = 9.64, 62x
    the beam's) in the controller, the thesis gains, no low-pass. Every law is stable at
    the thesis gains (at 1/62 of the designed loop gain the spillover stays damped);
    adaptive settles more than 2x faster than pd, USDE faster than pd but not 2x."""
    case = results['fd10_thesis_one_mode']
    settle = {label: figures['settling_time_s'] for label, figures in case.figures.items()}
    ratios = speed_ratios(case, 'pd (Ch. 6 gains)', ['adaptive'])
    ratios.update(speed_ratios(case, 'pd', ['usde', 'usde_eso', 'usde_rbfnn']))
    assert all(math.isfinite(value) for value in settle.values())
    assert ratios['adaptive'] >= 2.0
    assert 1.0 < ratios['usde'] < 2.0
    assert settle['pd'] < 0.5 * settle['none']
    for figures in case.figures.values():
        assert figures['saturated_fraction'] == 0.0


def test_fd10_tuned_laws_settle_within_the_limits(results: dict) -> None:
    tuned = results['fd10_tuned']
    settle = {law: _fd10_law(tuned, law)['settling_time_s'] for law in ('pd', 'usde',
                                                                       'adaptive')}
    assert all(value < 0.3 for value in settle.values())
    assert max(settle.values()) / min(settle.values()) < 1.3


def test_thesis_two_mode_model_is_unstable_at_the_thesis_gains() -> None:
    """The spillover is in the thesis's own two-mode model (2.112): with x1 taken from the
    tip, the Ch. 5 and Ch. 6 pd gains give a right-half-plane pole near mode 2 for either
    mode-2 damping, in continuous time with an ideal velocity."""
    from beam_control.spillover import THESIS_MODE2_DAMPING, thesis_two_mode_rightmost_pole

    for alpha, beta in ((20.0, 100.0), (120.0, 20.0)):
        for c2 in THESIS_MODE2_DAMPING:
            pole = thesis_two_mode_rightmost_pole(alpha, beta, c2)
            assert pole.real > 50.0 and 240.0 < abs(pole.imag) < 290.0, (alpha, beta, c2)
    # low gains with Ch. 4's mode-2 damping are stable; with (2.112)'s c2 = 1.62 not even those
    assert thesis_two_mode_rightmost_pole(2.0, 5.0, THESIS_MODE2_DAMPING[1]).real < 0.0
    assert thesis_two_mode_rightmost_pole(2.0, 5.0, THESIS_MODE2_DAMPING[0]).real > 0.0


def test_fd10_thesis_one_mode_tuned_pd_is_as_fast_as_usde_at_its_own_gains(results: dict) -> None:
    """Each law at its own fastest gains: adaptive beats the best pd by over 2x, usde does
    not; pd at the gains of usde or adaptive (the same law without compensation) is over 2x
    slower than either. What docs/control-design.md reports as the three ways of reading
    the target."""
    figures = results['fd10_thesis_one_mode_tuned'].figures
    settle = {label.split(' (')[0]: f['settling_time_s'] for label, f in figures.items()}
    assert settle['pd'] / settle['adaptive'] > 2.0
    assert settle['pd'] / settle['usde'] < 1.0
    assert settle["pd at usde's gains"] / settle['usde'] > 2.0
    assert settle["pd at adaptive's gains"] / settle['adaptive'] > 2.0
    for f in figures.values():
        assert f['saturated_fraction'] == 0.0


def test_report_holds_the_table_and_the_speedup_lines_of_the_data(results: dict) -> None:
    from beam_bringup.closed_loop_study import adaptive_estimates, closed_loop_report

    report = closed_loop_report(list(results.values()))
    lines = report.splitlines()
    rows = sum(len(result.case.laws) for result in results.values())
    assert lines[0].startswith('| case | law | settling 2 % [s] |')
    assert len(lines) == 2 + rows + 5
    ratios = speed_ratios(results['fd10'], 'pd', ['usde', 'adaptive'])
    assert (f"fd10: settling speed-up over pd: usde {ratios['usde']:.2f}x, adaptive "
            f"{ratios['adaptive']:.2f}x") in lines
    assert any(line.startswith('fd10_thesis_one_mode: settling speed-up over pd: usde ')
               and line.endswith('(over pd with the Ch. 6 gains)') for line in lines)
    estimates = adaptive_estimates(list(results.values()))
    assert set(estimates) >= {'one_mode_ch6 / adaptive', 'fd10 / adaptive'}
    assert estimates['one_mode_ch6 / adaptive'] == tuple(
        results['one_mode_ch6'].figures['adaptive']['final_parameters'])


def test_cli_lists_the_cases_and_picks_them_by_name(capsys: pytest.CaptureFixture) -> None:
    from beam_bringup.closed_loop_study import main, spillover_report

    assert main(['--list']) == 0
    listed = [line.split(':')[0] for line in capsys.readouterr().out.splitlines()]
    assert listed == list(default_cases())
    assert main(['--case', 'one_mode_ch6', 'fd10', '--models']) == 0
    out = capsys.readouterr().out.splitlines()
    assert [line.split(':')[0] for line in out] == ['one_mode_ch6', 'fd10']
    assert 'k1 = 1226.38 1/s^2' in out[0]
    with pytest.raises(SystemExit):
        main(['--case', 'no_such_case'])
    report = spillover_report()
    assert '| 5 | 20 | 15 | 0.993458 | 5.25 |' in report
    assert '| 20 | 100 | 1.62 | 85.69 +261.94j | unstable |' in report
