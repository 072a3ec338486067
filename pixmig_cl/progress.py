"""Progress reports for the command line: tqdm bars on a terminal, plain lines elsewhere."""

from __future__ import annotations

import os
import sys
import threading
import time

# Work shorter than this shows no progress at all.
DELAY_S = 1.0
# Off a terminal (a log file), a line at most this often while the work goes on.
LOG_EVERY_S = 30.0


def _terminal_columns(stream) -> int:
    try:
        return os.get_terminal_size(stream.fileno()).columns
    except (AttributeError, OSError, ValueError):
        return 0


class Progress:
    """Progress of one kind of work (``"iterations"``, ``"tiles"``, ``"files"``).

    Call it as ``progress(done, total)``.  On a terminal it draws a tqdm bar
    that appears once the work has run for `DELAY_S`; when stderr is not a
    terminal it prints plain lines instead: one every `LOG_EVERY_S` while the
    work goes on and one when it ends, that one only if the work took
    `DELAY_S` and had more than one step; with ``quiet`` it prints nothing.
    With ``per`` > 1 the counts arrive in 1/per of a unit (`tiling`'s lattice
    strips in thousandths) and are shown as units with two decimals.
    """

    def __init__(self, label: str, unit: str, *, quiet: bool = False, stream=None,
                 leave: bool = False, per: int = 1):
        self.label, self.unit, self.quiet, self.leave = label, unit, quiet, leave
        self.per = per
        self.stream = sys.stderr if stream is None else stream
        self.start = self._last_line = time.monotonic()
        self.bar = None
        self.interactive = bool(getattr(self.stream, "isatty", lambda: False)())
        self._lock = threading.Lock()
        self._closed = threading.Event()

    def __call__(self, done: int, total: int):
        if self.quiet:
            return
        if self.interactive:
            if self.bar is None:
                from tqdm import tqdm

                # tqdm draws nothing on a terminal that reports a 0 x 0 size
                # (some ptys, serial consoles): give those 80 x 24.
                sized = _terminal_columns(self.stream) > 0
                shown = None if self.per == 1 else \
                    "{l_bar}{bar}| {n:.2f}/{total:g} " + self.unit + " [{elapsed}<{remaining}]"
                self.bar = tqdm(total=self._units(total), desc=self.label, unit=self.unit,
                                file=self.stream, bar_format=shown,
                                delay=max(DELAY_S - (time.monotonic() - self.start), 0.0),
                                leave=self.leave, dynamic_ncols=sized,
                                ncols=None if sized else 80, nrows=None if sized else 24)
                # tqdm redraws only when counted: a long step (one big tile) would
                # sit at 0 % with a frozen clock.
                threading.Thread(target=self._keep_time, daemon=True).start()
            self.bar.total = self._units(total)
            self.bar.update(self._units(done) - self.bar.n)
            if done >= total:
                self.close()
        else:
            now = time.monotonic()
            if done >= total > 1 and now - self.start >= DELAY_S:
                print(f"{self.label}: {self._count(done)}/{self._count(total)} {self.unit}",
                      file=self.stream)
            elif 0 < done < total and now - self._last_line >= LOG_EVERY_S:
                self._last_line = now
                print(f"{self.label}: {self._count(done)}/{self._count(total)} {self.unit} "
                      f"({100 * done // total} %, {now - self.start:.0f} s)", file=self.stream,
                      flush=True)

    def _units(self, count: int):
        return count if self.per == 1 else count / self.per  # whole counts stay ints

    def _count(self, value: int) -> str:
        if self.per == 1:
            return str(value)
        return f"{value / self.per:g}" if value % self.per == 0 else f"{value / self.per:.2f}"

    def _keep_time(self):
        """Redraw the bar twice a second (its elapsed time) until it is closed."""
        while not self._closed.wait(0.5):
            with self._lock:
                if self.bar is not None and time.monotonic() - self.start >= DELAY_S:
                    self.bar.refresh()

    def close(self):
        with self._lock:
            self._closed.set()
            if self.bar is not None:
                if not self.leave:
                    # tqdm.write (`say`) can draw a bar before its delay is up, and
                    # tqdm then thinks there is nothing to clear.
                    self.bar.clear()
                self.bar.close()
                self.bar = None


def say(text: str, stream=None):
    """Print a line to `stream` (stderr) above the progress bars drawn there.

    A plain print lands on the bar's own line (``files: 50%|...wrote b.png``);
    tqdm.write clears the bars, prints, and draws them again."""
    stream = sys.stderr if stream is None else stream
    tqdm = sys.modules.get("tqdm")
    if tqdm is not None and getattr(tqdm.tqdm, "_instances", None):
        tqdm.tqdm.write(text, file=stream)
    else:
        print(text, file=stream)
