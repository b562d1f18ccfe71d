"""Progress of long commands through tqdm: a live bar on a terminal, whole lines off it.

On a terminal :func:`progress` draws tqdm's bar, redrawn in place. Off a terminal (a CI
log, a pipe, a file) a bar redrawn with carriage returns piles up into one endless line, so
there it writes a complete line, ending in a newline, each time another tenth of the total
is done and at least every :data:`LINE_INTERVAL_S` of wall time, and a last line when the
work ends. Every long command (the runner, the closed-loop study) reports through it::

    with progress(12000, 'fd10 / pd', unit='samples') as bar:
        for chunk in chunks:
            ...
            bar.update(len(chunk))      # or bar.update_to(samples_done)
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
import math
import sys
import time
from typing import TextIO

from tqdm import tqdm

#: Off a terminal: the longest wall time between two lines [s] (a line also comes at every
#: tenth of the total).
LINE_INTERVAL_S = 5.0

#: Off a terminal: a line each time this fraction of the total is done.
LINE_FRACTION = 0.1


def is_terminal(stream: object) -> bool:
    """Whether ``stream`` is an open terminal."""
    isatty = getattr(stream, 'isatty', None)
    if isatty is None:
        return False
    try:
        return bool(isatty())
    except ValueError:          # a closed file
        return False


class _Bar(tqdm):
    """tqdm without its monitor thread: every redraw is asked for by :class:`Progress`."""

    monitor_interval = 0


class _LineWriter:
    """The file tqdm writes to off a terminal: each redraw becomes one line of ``stream``
    (carriage returns and the padding tqdm adds to erase the previous draw dropped)."""

    def __init__(self, stream: TextIO) -> None:
        self._stream = stream
        self.encoding = getattr(stream, 'encoding', None) or 'utf-8'

    def write(self, text: str) -> int:
        line = text.replace('\r', '').strip()
        if line:
            self._stream.write(line + '\n')
        return len(text)

    def flush(self) -> None:
        self._stream.flush()


class Progress:
    """One progress bar; use :func:`progress`, which closes it.

    Parameters
    ----------
    total : float or None
        The amount of work (samples, seconds of simulated time); None if unknown (then
        off a terminal a line comes every :data:`LINE_INTERVAL_S`).
    description : str
        Shown before the bar.
    unit : str
        Unit of ``total`` ('samples', 's', 'runs').
    stream : text file, optional
        Where to write (default ``sys.stderr``).
    terminal : bool, optional
        Draw a live bar (True) or lines (False); default: whether ``stream`` is a terminal.
    enabled : bool
        False: count, but write nothing.
    """

    def __init__(self, total: float | None, description: str = '', unit: str = 'it',
                 stream: TextIO | None = None, terminal: bool | None = None,
                 enabled: bool = True) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.terminal = is_terminal(self.stream) if terminal is None else bool(terminal)
        self._lines = None if self.terminal else _LineWriter(self.stream)
        self.done: float = 0
        self.total = total
        self._next_line_done = LINE_FRACTION * total if total else math.inf
        self._last_line_s = time.monotonic()
        # A float total (seconds of sim time) reads best with 3 significant digits.
        scale = isinstance(total, float)
        self._bar = _Bar(
            total=total, desc=description or None, unit=unit, file=self._lines or self.stream,
            disable=not enabled, leave=True, unit_scale=scale, dynamic_ncols=self.terminal,
            ascii=None if self.terminal else True,
            # Off a terminal tqdm never redraws by itself; _line() decides when.
            mininterval=0.1 if self.terminal else math.inf,
            maxinterval=10.0 if self.terminal else math.inf, miniters=None if self.terminal
            else 1)

    def update(self, amount: float = 1) -> None:
        """``amount`` more of the work is done."""
        self.update_to(self.done + amount)

    def update_to(self, done: float) -> None:
        """``done`` of the work is done so far (a count that only grows; calling it with no
        progress keeps the elapsed time shown up to date while the work stalls)."""
        if done > self.done:
            self._bar.update(done - self.done)
            self.done = done
        elif self.terminal:
            if time.monotonic() - self._last_line_s >= 1.0:
                self._last_line_s = time.monotonic()
                self._bar.refresh()
            return
        if self._lines is not None:
            self._line()

    def restart(self, description: str | None = None) -> None:
        """Count again from 0, with the clock started now: the rate and the time left then
        leave out a wait before the work began (the runner waits for the graph)."""
        self.done = 0
        self._next_line_done = LINE_FRACTION * self.total if self.total else math.inf
        self._last_line_s = time.monotonic()
        if description is not None:
            self._bar.set_description_str(description, refresh=False)
        self._bar.reset(total=self.total)

    def set_description(self, description: str) -> None:
        """Change the text before the bar (shown at its next redraw)."""
        self._bar.set_description_str(description, refresh=self.terminal)

    def write(self, text: str) -> None:
        """A message line that does not break the bar."""
        if self.terminal:
            self._bar.write(text, file=self.stream)
        else:
            self.stream.write(text.rstrip('\n') + '\n')

    def close(self) -> None:
        """Draw the final state (its own line off a terminal) and stop."""
        self._bar.close()

    def _line(self) -> None:
        """Off a terminal: write a line if another tenth is done or the interval passed
        (the line at the end comes from :meth:`close`)."""
        now = time.monotonic()
        if self.total and self.done >= self.total:
            return
        if self.done < self._next_line_done and now - self._last_line_s < LINE_INTERVAL_S:
            return
        if self.total:
            step = LINE_FRACTION * self.total
            self._next_line_done = (math.floor(self.done / step + 1e-9) + 1) * step
        self._last_line_s = now
        self._bar.refresh()


@contextmanager
def progress(total: float | None, description: str = '', unit: str = 'it',
             stream: TextIO | None = None, terminal: bool | None = None,
             enabled: bool = True) -> Iterator[Progress]:
    """A :class:`Progress` bar for the ``with`` block, closed at its end (see the module
    docstring for what it writes on a terminal and off it)."""
    bar = Progress(total, description, unit, stream, terminal, enabled)
    try:
        yield bar
    finally:
        bar.close()
