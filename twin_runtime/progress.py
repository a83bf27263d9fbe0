"""A one-line progress bar on stderr for long `pneumatic-twins run`s (terminal only).

It appears only after ``delay_s`` of wall time (runs shorter than ~2 s show nothing), redraws at most
``interval_s`` apart, and clears itself before log lines (use :meth:`stream` as the log stream).
"""
from __future__ import annotations

import sys
import time


class ProgressBar:
    def __init__(self, total_ns: int, stream=None, *, delay_s: float = 2.0,
                 interval_s: float = 0.1, width: int = 30, enabled: bool = True):
        self.total_ns = max(int(total_ns or 0), 1)
        self.out = sys.stderr if stream is None else stream
        self.delay_s = delay_s
        self.interval_s = interval_s
        self.width = width
        self.enabled = enabled
        self._t0 = time.perf_counter()
        self._last_draw = 0.0
        self._shown = False
        self._last_ns = 0

    def update(self, t_ns: int) -> None:
        self._last_ns = t_ns
        if not self.enabled:
            return
        now = time.perf_counter()
        if now - self._t0 < self.delay_s or now - self._last_draw < self.interval_s:
            return
        self._last_draw = now
        self._draw(now)

    def _draw(self, now: float) -> None:
        frac = min(max(self._last_ns / self.total_ns, 0.0), 1.0)
        filled = int(round(frac * self.width))
        self.out.write(f"\r[{'#' * filled}{'.' * (self.width - filled)}] "
                       + self._text(frac, now - self._t0))
        self.out.flush()
        self._shown = True

    def _text(self, frac: float, wall: float) -> str:
        """What follows the bar: the share done, sim time and speed."""
        rtf = (self._last_ns / 1e9) / wall if wall > 0 else 0.0
        return (f"{frac * 100:5.1f}%  sim {self._last_ns / 1e9:9.2f} / {self.total_ns / 1e9:.2f} s  "
                f"x{rtf:,.0f} real time ")

    def clear(self) -> None:
        if self._shown:
            self.out.write("\r\033[K")
            self.out.flush()
            self._shown = False

    def finish(self) -> None:
        self.clear()
        self.enabled = False

    def stream(self, target=None):
        """A file-like for log lines: clears the bar before each write."""
        bar = self
        target = self.out if target is None else target

        class _Stream:
            def write(self, text):
                bar.clear()
                return target.write(text)

            def flush(self):
                target.flush()

        return _Stream()
