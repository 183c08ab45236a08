"""Progress of a command on stderr, with the time left."""

from __future__ import annotations

import sys
import time as _time

from vbitools.progress import listening


#: Progress lines now drawn on a terminal without their newline (a warning ends them first).
OPEN_LINES: list = []


def end_progress_lines() -> None:
    """End every progress line still open on a terminal, so that the next message starts a line of its own."""
    for bar in list(OPEN_LINES):
        bar.end_line()


def duration(seconds: float) -> str:
    seconds = max(0.0, float(seconds))
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.1f} min"
    return f"{seconds / 3600:.1f} h"


def time_left(fraction: float, elapsed: float) -> float | None:
    """Seconds left if the rest goes at the pace so far (None until 1 % and half a second are done, and at the end)."""
    if fraction >= 1.0 or fraction < 0.01 or elapsed < 0.5:
        return None
    return elapsed * (1.0 - fraction) / fraction


class ProgressBar:
    """Progress of a command on stderr, with the time left, for runs longer than ``delay`` seconds.

    Call it with the completed fraction (0-1) of the command's own stage
    (``stage``: the simulation, the passes, the estimators); inside the
    ``with`` block it also listens to :func:`vbitools.progress.report`, so
    the long steps deep inside (tuning, searches, MHE windows) show their
    own fraction and time left.  On a terminal the line is redrawn in place
    (``\\r``) at most every ``redraw`` seconds; anywhere else (a log file, a
    pipe) it writes whole lines only, one at most every ``interval`` seconds
    per stage.  A warning printed meanwhile ends the line first.

    Parameters
    ----------
    label : str
        Start of the line, e.g. ``"estimate paper-two-axle"``.
    stage : str
        Name of the fractions given by calling the bar.
    delay : float
        Nothing is shown before this many seconds, s.
    stream : file, optional
        Default ``sys.stderr``.
    interval : float
        Seconds between two lines of one stage when the stream is not a terminal, s.
    redraw : float
        Seconds between two redraws on a terminal, s.
    """

    def __init__(self, label: str, *, stage: str = "", delay: float = 2.0, stream=None, interval: float = 10.0,
                 redraw: float = 0.2):
        self.label, self.stage, self.delay, self.interval, self.redraw = label, stage, delay, interval, redraw
        self.stream = sys.stderr if stream is None else stream
        self._terminal = bool(getattr(self.stream, "isatty", lambda: False)())
        self._shown = False          # a line was written
        self._open = False           # a terminal line is drawn without its newline
        self._stages: dict[str, list] = {}   # stage -> [fraction, start time, last line time]
        self._inner: str | None = None
        self._drawn = -float("inf")

    def __enter__(self) -> ProgressBar:

        self._start = _time.perf_counter()
        self._listening = listening(self.report)
        self._listening.__enter__()
        return self

    def __call__(self, fraction: float) -> None:
        self.report(self.stage, fraction, outer=True)

    def report(self, stage: str, fraction: float, *, outer: bool = False) -> None:
        """Record that ``stage`` is ``fraction`` (0-1) done and redraw when due (a progress listener)."""
        now = _time.perf_counter()
        fraction = min(max(float(fraction), 0.0), 1.0)
        state = self._stages.get(stage)
        if state is None or (fraction < state[0] and not outer):   # a stage run again (one pass after another)
            state = self._stages[stage] = [fraction, self._start if outer else now, -float("inf")]
        state[0] = fraction
        if not outer:
            self._inner = stage if fraction < 1.0 else None
        if now - self._start < self.delay:
            return
        if self._terminal:
            if now - self._drawn < self.redraw and fraction < 1.0:
                return
            self._drawn = now
            self.stream.write(f"\r{self._line(now)}\x1b[K")
            self._open = True
            if self not in OPEN_LINES:
                OPEN_LINES.append(self)
        else:
            shown = stage if not outer or self._inner is None else self._inner
            if now - self._stages[shown][2] < self.interval:
                return
            self._stages[shown][2] = now
            self.stream.write(self._line(now) + "\n")
        self.stream.flush()
        self._shown = True

    def _line(self, now: float) -> str:
        texts = []
        outer = self._stages.get(self.stage)
        inner = self._stages.get(self._inner) if self._inner is not None else None
        if outer is not None and (inner is None or outer[0] < 1.0):
            texts.append(self._stage_text(self.stage, outer, now, bar=inner is None))
        if inner is not None:
            texts.append(self._stage_text(self._inner, inner, now, bar=True))
        return f"{self.label}: {', '.join(texts)}; {duration(now - self._start)} so far"

    @staticmethod
    def _stage_text(stage: str, state, now: float, *, bar: bool) -> str:
        fraction, start = state[0], state[1]
        text = f"{stage} " if stage else ""
        if bar:
            filled = int(30 * fraction)
            text += f"[{'#' * filled}{'.' * (30 - filled)}] "
        text += f"{100 * fraction:.0f}%"
        left = time_left(fraction, now - start)
        if left is not None:
            text += f" (about {duration(left)} left)"
        return text

    def end_line(self) -> None:
        """End the line drawn on a terminal (before a warning or at the end)."""
        if self._open:
            self.stream.write("\n")
            self.stream.flush()
            self._open = False
        if self in OPEN_LINES:
            OPEN_LINES.remove(self)

    def __exit__(self, *exc) -> bool:
        self._listening.__exit__(*exc)
        self.end_line()
        return False


class StudyProgressBar:
    """Runs done / total with the ETA on stderr: redrawn on a terminal, a line every 10 s in a log."""

    def __init__(self, label: str, *, stream=None, interval: float = 10.0):
        self.label, self.interval = label, interval
        self.stream = sys.stderr if stream is None else stream
        self._terminal = hasattr(self.stream, "isatty") and self.stream.isatty()
        self._last = -float("inf")
        self._shown = False

    def __enter__(self):
        return self

    def __call__(self, progress) -> None:
        now = _time.perf_counter()
        last = progress.done == progress.total
        if not self._terminal and not last and now - self._last < self.interval:
            return
        self._last = now
        filled = int(30 * progress.done / max(progress.total, 1))
        eta = progress.eta
        eta_text = "" if eta != eta else f", ETA {duration(eta)}"
        failed = f", {progress.failed} failed" if progress.failed else ""
        line = (f"{self.label} [{'#' * filled}{'.' * (30 - filled)}] {progress.done}/{progress.total} runs"
                f"{failed}, {duration(progress.elapsed)}{eta_text}")
        if self._terminal:
            self.stream.write(f"\r{line}\x1b[K")
            self._open = True
            if self not in OPEN_LINES:
                OPEN_LINES.append(self)
        else:
            self.stream.write(line + "\n")
        self.stream.flush()
        self._shown = True

    def end_line(self) -> None:
        """End the line drawn on a terminal (before a warning or at the end)."""
        if getattr(self, "_open", False):
            self.stream.write("\n")
            self.stream.flush()
            self._open = False
        if self in OPEN_LINES:
            OPEN_LINES.remove(self)

    def __exit__(self, *exc) -> bool:
        self.end_line()
        return False
