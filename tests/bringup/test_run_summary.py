"""The run summary's counts of node log messages (issue 12: watchdog trips, rejected
commands, sign-check refusals, saturation warnings)."""

from __future__ import annotations

from pathlib import Path

from beam_bringup.run import count_log_messages, LOG_MESSAGES


def test_log_messages_are_counted_per_kind(tmp_path: Path) -> None:
    (tmp_path / 'plant.log').write_text(
        '[WARN] command stamped 5 ns is ahead of sample 4 ns; ignored\n'
        '[WARN] command stamped 6 ns is ahead of sample 4 ns; ignored\n')
    (tmp_path / 'controller.log').write_text(
        '[WARN] no valid sample for 2 sample periods (wall clock): commanding 0 V until '
        'samples return\n'
        '[ERROR] wrong input-gain sign: the model has W1(L) b1 = ...\n'
        '[WARN] command saturated for 1 s (saturation_warn_after_s)\n')
    counts = count_log_messages(tmp_path, quiet=True)
    assert counts == {'ahead_of_sample_messages': 2, 'watchdog_trip_messages': 1,
                      'sign_check_refusal_messages': 1, 'saturation_messages': 1}
    assert set(counts) == set(LOG_MESSAGES)
    assert count_log_messages(tmp_path, quiet=False) == {}
