"""Progress bars on stderr, with rate and ETA, for every step that takes more than a few seconds.

A bar is drawn only when stderr is a terminal and the command was not given ``--quiet``
(:func:`configure`); otherwise it is a no-op, so pipes, logs and tests see nothing. The CLI calls
:func:`configure` once per command; the jobs and the recordings call :func:`bar`. No third-party
import: any layer from ``jobs`` up may use it.

Rendering: ``label [#####-----] done/total unit  rate unit/s  ETA 12 s``, redrawn at most 10
times a second with ``\\r`` and finished with a newline.
"""

from __future__ import annotations

import sys
import time

_state = {"quiet": False}


def configure(quiet: bool) -> None:
    """Set once per command: ``quiet=True`` turns every bar off."""
    _state["quiet"] = bool(quiet)


def enabled() -> bool:
    """Bars are drawn: not ``--quiet`` and stderr is a terminal."""
    try:
        return not _state["quiet"] and sys.stderr.isatty()
    except (AttributeError, ValueError):
        return False


def _duration(s: float) -> str:
    if s != s or s == float("inf"):
        return "?"
    s = int(round(s))
    return (
        f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}"
        if s >= 3600
        else (f"{s // 60}:{s % 60:02d}" if s >= 60 else f"{s} s")
    )


class Bar:
    """One progress bar: ``total`` units (configurations, parts, figures...) of ``unit``.

    Use as a context manager (the line is closed on exit, also on an exception) or call
    :meth:`close`. ``update(k)`` adds ``k`` done units."""

    WIDTH = 24

    def __init__(self, total: float, unit: str, label: str = "", on: bool | None = None) -> None:
        self.total, self.unit, self.label = max(0, int(total)), unit, label
        self.on = enabled() if on is None else on
        self.done = 0
        self.t0 = time.perf_counter()
        self._last = 0.0
        self._drawn = False

    def restart(self, total: int, label: str) -> None:
        """A new pass on the same line (e.g. each evaluation of ``select --workspace``)."""
        self.total, self.label, self.done = max(0, int(total)), label, 0
        self.t0 = time.perf_counter()
        self._last = 0.0

    def update(self, k: float = 1) -> None:
        self.done += int(k)
        if not self.on:
            return
        now = time.perf_counter()
        if now - self._last < 0.1 and self.done < self.total:
            return
        self._last = now
        self._draw(now)

    def line(self, now: float | None = None) -> str:
        """The bar's text (also for tests)."""
        el = (now or time.perf_counter()) - self.t0
        frac = min(1.0, self.done / self.total) if self.total else 1.0
        fill = int(self.WIDTH * frac)
        rate = self.done / el if el > 0 else 0.0
        eta = (self.total - self.done) / rate if rate > 0 else float("nan")
        head = f"{self.label} " if self.label else ""
        speed = f"{rate:,.0f}" if rate >= 10 or rate == 0 else f"{rate:.2g}"
        return (
            f"{head}[{'#' * fill}{'-' * (self.WIDTH - fill)}] {int(round(self.done)):,}/{self.total:,} {self.unit}  "
            f"{speed} {self.unit}/s  ETA {_duration(eta) if self.done < self.total else '0 s'}"
        )

    def _draw(self, now: float) -> None:
        try:
            sys.stderr.write("\r" + self.line(now) + "\x1b[K")
            sys.stderr.flush()
            self._drawn = True
        except (OSError, ValueError):
            self.on = False

    def close(self) -> None:
        if self.on and self._drawn:
            try:
                self._draw(time.perf_counter())
                sys.stderr.write("\n")
                sys.stderr.flush()
            except (OSError, ValueError):
                pass
        self.on = False

    def __enter__(self) -> Bar:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class Passes:
    """Progress of repeated passes over the same configurations (``select --workspace``): the
    :class:`~pipeline.selection.problem.Problem` calls ``start(N)`` per pass, ``update(k)`` per block."""

    def __init__(self, label: str) -> None:
        self.label, self.passes = label, 0
        self.bar = Bar(0, "cfg", label)

    def start(self, total: int) -> None:
        self.passes += 1
        self.bar.restart(total, f"{self.label} pass {self.passes}")

    def update(self, k: int) -> None:
        self.bar.update(k)

    def close(self) -> None:
        self.bar.close()


def bar(total: int, unit: str, label: str = "") -> Bar:
    """A :class:`Bar`, drawn only when :func:`enabled`."""
    return Bar(total, unit, label)
