"""Rate-limited logging that costs tens of microseconds, not milliseconds.

rclpy's logger finds its caller on every call, throttled or not (``throttle_duration_sec``
is checked afterwards): ``inspect.getframeinfo`` and ``os.path.realpath`` over the stack,
about 0.8 ms per call on an idle 2-core machine of this project, 2-7 ms under load, and
some 40 ms for the first call from a file. In a node answering every sample at 800 Hz a
burst of such calls (a watchdog tripping at each hiccup of the stream, a warning per
rejected command) stalls the loop for several samples.

:class:`LogThrottle` decides in Python first, at most one message per key every
``period_s`` (saying how many it left out), and hands a message to the same rcutils function
rclpy's logger ends in, with the caller read straight from the frame (about 20 us). Where
that function is missing (another rclpy) or the logger is not an rclpy one, it calls the
logger's own method.
"""

from __future__ import annotations

import sys
import time
from typing import Any

try:
    from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
    from rclpy.impl.logging_severity import LoggingSeverity
    _RCUTILS_LOG = _rclpy.rclpy_logging_rcutils_log
except (ImportError, AttributeError):      # pragma: no cover - other rclpy versions
    _RCUTILS_LOG = None

from beam_msgs_py.checks import nonnegative_number


class LogThrottle:
    """At most one message per key every ``period_s`` of wall time [s].

    Parameters
    ----------
    logger : rclpy logger
        ``node.get_logger()``.
    period_s : float
        Shortest wall time between two messages of one key [s].
    """

    def __init__(self, logger: Any, period_s: float = 1.0) -> None:
        self.logger = logger
        self.period_s = nonnegative_number('period_s', period_s)
        self._last: dict[str, float] = {}
        self.skipped: dict[str, int] = {}
        self._direct = (_RCUTILS_LOG is not None and hasattr(logger, 'is_enabled_for')
                        and isinstance(getattr(logger, 'name', None), str))

    def _due(self, key: str, message: str) -> str | None:
        """The text to log now for ``key``, or None to skip it."""
        now = time.monotonic()
        last = self._last.get(key)
        if last is not None and now - last < self.period_s:
            self.skipped[key] = self.skipped.get(key, 0) + 1
            return None
        self._last[key] = now
        skipped = self.skipped.pop(key, 0)
        return f'{message} ({skipped} similar messages left out)' if skipped else message

    def _log(self, severity: Any, fallback: str, text: str) -> None:
        if not self._direct:
            getattr(self.logger, fallback)(text)
            return
        if not self.logger.is_enabled_for(severity):
            return
        caller = sys._getframe(2)       # the node method that called info() or warning()
        _RCUTILS_LOG(severity, self.logger.name, text, caller.f_code.co_name,
                     caller.f_code.co_filename, caller.f_lineno)

    def info(self, key: str, message: str) -> bool:
        """Log ``message`` at INFO unless ``key`` was logged within the period; True if
        logged."""
        text = self._due(key, message)
        if text is not None:
            self._log(LoggingSeverity.INFO if self._direct else None, 'info', text)
        return text is not None

    def warning(self, key: str, message: str) -> bool:
        """As :meth:`info`, at WARN."""
        text = self._due(key, message)
        if text is not None:
            self._log(LoggingSeverity.WARN if self._direct else None, 'warning', text)
        return text is not None
