"""Progress output: whole lines off a terminal (logs, pipes), a live bar on one."""

from __future__ import annotations

import io

import pytest

from beam_bringup import progress as progress_module
from beam_bringup.progress import progress


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_off_a_terminal_a_line_per_tenth_each_ending_in_a_newline() -> None:
    """12000 samples in chunks of 100, written to a pipe-like stream: a first line, one per
    tenth and a last one; no carriage return, no line longer than a terminal's."""
    stream = io.StringIO()
    with progress(12000, 'fd10 / pd', unit='samples', stream=stream) as bar:
        for _ in range(120):
            bar.update(100)
    text = stream.getvalue()
    assert '\r' not in text
    assert text.endswith('\n')
    lines = text.splitlines()
    assert 10 <= len(lines) <= 12
    assert all(len(line) < 120 for line in lines)
    assert all(line.startswith('fd10 / pd:') for line in lines)
    assert '0/12000' in lines[0]
    assert '12000/12000' in lines[-1] and '100%' in lines[-1]
    percents = [int(line.split('%')[0].rsplit(' ', 1)[-1]) for line in lines]
    assert percents == sorted(percents)


def test_off_a_terminal_a_slow_run_still_writes_every_few_seconds(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """Without a total (or between tenths) a line comes every LINE_INTERVAL_S of wall time."""
    now = [1000.0]
    monkeypatch.setattr(progress_module.time, 'monotonic', lambda: now[0])
    stream = io.StringIO()
    with progress(None, 'sweep', unit='runs', stream=stream) as bar:
        for _ in range(30):
            now[0] += 1.0
            bar.update(1)
    lines = stream.getvalue().splitlines()
    # the first line, one per 5 s of the 30 s, the last
    assert 1 + 30 // int(progress_module.LINE_INTERVAL_S) <= len(lines) <= 3 + 30 // int(
        progress_module.LINE_INTERVAL_S)
    assert '30runs' in lines[-1].replace(' ', '')


def test_float_totals_and_messages_off_a_terminal() -> None:
    """Simulated seconds as the runner reports them, with a message between the lines."""
    stream = io.StringIO()
    with progress(10.0, '[run x] sim time', unit='s', stream=stream) as bar:
        bar.update_to(2.5)
        bar.write('a message')
        bar.update_to(2.4)          # never backwards
        bar.update_to(10.0)
    lines = stream.getvalue().splitlines()
    assert 'a message' in lines
    assert '10.0/10.0' in lines[-1]
    assert bar.done == 10.0


def test_on_a_terminal_a_live_bar_and_disabled_writes_nothing() -> None:
    terminal = _Terminal()
    with progress(100, 'live', stream=terminal) as bar:
        for _ in range(100):
            bar.update()
    assert bar.terminal
    assert '\r' in terminal.getvalue()
    assert '100/100' in terminal.getvalue()
    silent = io.StringIO()
    with progress(100, 'silent', stream=silent, enabled=False) as bar:
        bar.update(100)
    assert silent.getvalue() == ''
    assert bar.done == 100


def test_restart_counts_from_zero_with_a_new_description() -> None:
    """The runner's bar waits for the first sample, then restarts on sim time."""
    stream = io.StringIO()
    with progress(4.0, 'waiting for the first sample', unit='s', stream=stream) as bar:
        bar.restart('sim time')
        for k in range(1, 41):
            bar.update_to(0.1 * k)
    lines = stream.getvalue().splitlines()
    assert lines[0].startswith('waiting for the first sample:')
    assert all(line.startswith('sim time:') for line in lines[1:])
    assert 10 <= len(lines) <= 13
    assert '4.00/4.00' in lines[-1]


def test_a_stalled_run_still_writes_a_line_every_few_seconds(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """No progress for 20 s (the runner waiting for the graph): lines keep coming."""
    now = [50.0]
    monkeypatch.setattr(progress_module.time, 'monotonic', lambda: now[0])
    stream = io.StringIO()
    with progress(10.0, 'waiting', unit='s', stream=stream) as bar:
        for _ in range(40):
            now[0] += 0.5
            bar.update_to(0.0)
    lines = stream.getvalue().splitlines()
    assert 1 + 20 // int(progress_module.LINE_INTERVAL_S) <= len(lines) <= 3 + 20 // int(
        progress_module.LINE_INTERVAL_S)
