"""A one-line progress bar on stderr: simulated time against tmax, steps, speed and ETA.

Shown only when the stream is a terminal (or when forced), so that logs and CI output stay
clean; redrawn at most every ``min_interval`` seconds. Standard library only.
"""

from __future__ import annotations

import sys
import time as _time


def _clock(seconds: float) -> str:
    if seconds != seconds or seconds == float("inf"):
        return "--:--"
    seconds = int(round(seconds))
    h, rest = divmod(seconds, 3600)
    m, s = divmod(rest, 60)
    return f"{h:d}:{m:02d}:{s:02d}" if h else f"{m:02d}:{s:02d}"


class ProgressBar:
    """Progress of a run towards ``tmax``.

    Parameters
    ----------
    tmax : float
        End time of the run (code units).
    t0 : float
        Start time (a restarted run starts later).
    stream : file, optional
        Where to draw; ``sys.stderr`` by default.
    force : bool
        Draw even when ``stream`` is not a terminal.
    width : int
        Characters of the bar itself.
    min_interval : float
        Seconds between redraws.
    """

    def __init__(
        self,
        tmax: float,
        *,
        t0: float = 0.0,
        stream=None,
        force: bool = False,
        width: int = 30,
        min_interval: float = 0.2,
    ):
        self.tmax = float(tmax)
        self.t0 = float(t0)
        self.stream = sys.stderr if stream is None else stream
        isatty = getattr(self.stream, "isatty", None)
        self.enabled = bool(force or (isatty is not None and isatty()))
        self.width = width
        self.min_interval = min_interval
        self._start = _time.monotonic()
        self._last_draw = -float("inf")
        self._updates = 0
        self._drawn = False
        self._last: tuple[float, int] | None = None
        self._bins = ""

    def line(self, time: float, step: int, elapsed: float) -> str:
        """The text of the bar for simulated time ``time`` after ``elapsed`` wall seconds."""
        span = self.tmax - self.t0
        frac = 1.0 if span <= 0 else min(max((time - self.t0) / span, 0.0), 1.0)
        filled = int(round(frac * self.width))
        bar = "#" * filled + "-" * (self.width - filled)
        rate = self._updates / elapsed if elapsed > 0 else 0.0
        eta = elapsed * (1.0 - frac) / frac if frac > 0 else float("inf")
        return (
            f"[{bar}] {100 * frac:5.1f}%  t = {time:.4g}/{self.tmax:.4g}  step {step}  "
            f"{self._bins}{rate:.3g} particle-updates/s  ETA {_clock(eta)}"
        )

    def update(
        self, sim=None, *, time: float | None = None, step: int | None = None, n: int | None = None
    ) -> None:
        """Record one step and redraw if due.

        Parameters
        ----------
        sim : Simulation or alike, optional
            Supplies ``time``, ``step_count`` and the particle updates of the step
            (``updates``, else ``state.n``); on block steps (``clock``) the line also shows
            the active particles and the bins in use.
        time, step, n : optional
            The same, given directly (override ``sim``).
        """
        if sim is not None:
            time = sim.time if time is None else time
            step = sim.step_count if step is None else step
            n = getattr(sim, "updates", sim.state.n) if n is None else n
            clock = getattr(sim, "clock", None)
            if clock is not None:
                bins = clock.bins
                span = f"{int(bins.min())}-{int(bins.max())}" if bins.size else "-"
                self._bins = f"active {int(n)}  bins {span}  "
        step = int(step or 0)
        self._updates += int(n or 0)
        self._last = (float(time or 0.0), step)
        if not self.enabled:
            return
        now = _time.monotonic()
        done = time is not None and time >= self.tmax * (1.0 - 1e-12)
        if now - self._last_draw < self.min_interval and not done:
            return
        self._draw(now)

    def _draw(self, now: float) -> None:
        self._last_draw = now
        time, step = self._last
        self.stream.write("\r" + self.line(time, step, now - self._start))
        self.stream.flush()
        self._drawn = True

    def close(self) -> None:
        """End the line so that later output starts on a fresh one."""
        if self.enabled and self._last is not None:
            self._draw(_time.monotonic())  # the final state, even if the last one was skipped
        if self.enabled and self._drawn:
            self.stream.write("\n")
            self.stream.flush()
            self._drawn = False

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
