"""Progress on stderr: episodes done, episodes/s, ETA.

On a terminal one line is rewritten in place (``\\r``) at most 5 times a second; otherwise (a log
file, CI) a full line is printed every ``interval_s`` seconds. ``quiet`` prints nothing.
The rate counts only the episodes run by this process, so a resumed sweep's ETA is honest.
"""

from __future__ import annotations

import math
import sys
import time


def _fmt_eta(s: float) -> str:
    if not math.isfinite(s):
        return "?"
    s = round(s)
    h, rem = divmod(s, 3600)
    m, sec = divmod(rem, 60)
    return f"{h}h{m:02d}m{sec:02d}s" if h else (f"{m}m{sec:02d}s" if m else f"{sec}s")


class Progress:
    def __init__(self, total: int, done: int = 0, *, quiet: bool = False, stream=None,
                 interval_s: float = 5.0, label: str = "sweep"):
        self.total = int(total)
        self.done = int(done)
        self.start_done = int(done)
        self.quiet = quiet
        self.stream = stream if stream is not None else sys.stderr
        self.interval_s = interval_s
        self.label = label
        self.t0 = time.perf_counter()
        self._last = 0.0
        try:
            self.tty = bool(self.stream.isatty())
        except (AttributeError, ValueError):
            self.tty = False
        if not quiet and done:
            self._emit(f"{self.label}: resuming, {done}/{total} episodes already done", final=True)

    def restart(self) -> None:
        """Start the clock of the rate and ETA now."""
        self.t0 = time.perf_counter()

    def message(self, text: str) -> None:
        if not self.quiet:
            self._emit(f"{self.label}: {text}", final=True)

    def line(self) -> str:
        el = time.perf_counter() - self.t0
        ran = self.done - self.start_done
        rate = ran / el if el > 0 else 0.0
        left = self.total - self.done
        eta = left / rate if rate > 0 else float("inf")
        pct = 100.0 * self.done / self.total if self.total else 100.0
        return (f"{self.label}: {self.done}/{self.total} episodes ({pct:.1f}%), "
                f"{rate:.1f} episodes/s, ETA {_fmt_eta(eta)}")

    def update(self, n: int) -> None:
        self.done += int(n)
        if self.quiet:
            return
        now = time.perf_counter()
        gap = 0.2 if self.tty else self.interval_s
        if now - self._last >= gap or (self.tty and self.done >= self.total):
            self._last = now
            self._emit(self.line())

    def close(self) -> None:
        if self.quiet:
            return
        el = time.perf_counter() - self.t0
        self._emit(self.line() + f", {el:.1f} s elapsed", final=True)

    def _emit(self, text: str, final: bool = False) -> None:
        try:
            if self.tty:
                self.stream.write("\r\x1b[K" + text + ("\n" if final else ""))
            else:
                self.stream.write(text + "\n")
            self.stream.flush()
        except (OSError, ValueError):  # a closed pipe must not kill the sweep
            pass
