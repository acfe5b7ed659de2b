"""Progress of long work on stderr: a tqdm bar on a terminal, plain lines in a log.

    with Progress("simulate", total=n_samples, time_total_s=566.0) as progress:
        progress.update(120_001, time_s=12.0)

On a terminal (the stream's ``isatty()``) it is a tqdm bar, refreshed a few times a
second and at least once a second while nothing moves. Anywhere else (a CI log, a
pipe, a file) it prints one newline-terminated line every ``interval`` s (5 s by
default; never carriage returns) and, if it printed any, a last one when it closes,
formatted by tqdm too, e.g.::

    simulate: 1.02M/2.83M samples (36 %), simulated 203.5/566 s, 160k samples/s, elapsed 00:06, ETA 00:11

Both show what is done of the total, the simulated (experiment) time, the rate per
wall-clock second and the ETA. ``PEA_STAGE_PROGRESS`` = ``bar``, ``lines`` or
``off`` overrides the choice (default ``auto``); ``PEA_STAGE_PROGRESS_INTERVAL``
sets the seconds between two lines in a log. Nothing is shown until ``delay`` s
have passed, and a log gets nothing from work shorter than the interval.

The trajectory node logs :func:`progress_line` every few seconds; ``python -m
pea_stage.progress follow LOG`` (what scripts/run_experiment.sh starts) turns those
lines of a node's log into a progress display. This module imports only the
standard library at import time (tqdm when a display is made), so any layer of the
package may use it.
"""

from __future__ import annotations

import argparse
import collections
import math
import os
import re
import signal
import sys
import threading
import time
from pathlib import Path

MODE_VARIABLE = "PEA_STAGE_PROGRESS"
INTERVAL_VARIABLE = "PEA_STAGE_PROGRESS_INTERVAL"
MODES = ("auto", "bar", "lines", "off")
LINE_INTERVAL_S = 5.0  # a log gets a line at least this often (the goal: every 10 s)
BAR_REFRESH_S = 0.2
RATE_WINDOW_S = 30.0  # the rate (and so the ETA) is measured over the last 30 s


def progress_line(done: int, total: int, t: float, end: float) -> str:
    """The line a node logs: ``progress: 1234/120001 samples, t = 0.1233 s of 12 s``."""
    return f"progress: {done}/{total} samples, t = {t:.4f} s of {end:g} s"


PROGRESS_LINE = re.compile(
    r"progress: (?P<done>\d+)/(?P<total>\d+) samples, "
    r"t = (?P<t>[-+0-9.eE]+) s of (?P<end>[-+0-9.eE]+) s")
DONE_LINE = re.compile(r"experiment done at t = ")


def parse_progress_line(line: str) -> tuple[int, int, float, float] | None:
    """(done, total, t, end) from a line holding :func:`progress_line`, else None."""
    match = PROGRESS_LINE.search(line)
    if match is None:
        return None
    return (int(match["done"]), int(match["total"]), float(match["t"]), float(match["end"]))


def display_mode(stream) -> str:
    """bar, lines or off for ``stream``, from PEA_STAGE_PROGRESS and isatty()."""
    mode = os.environ.get(MODE_VARIABLE, "auto").strip().lower() or "auto"
    if mode not in MODES:
        raise ValueError(f"{MODE_VARIABLE}={mode!r} is invalid: expected one of {', '.join(MODES)}")
    if mode != "auto":
        return mode
    return "bar" if _isatty(stream) else "lines"


def line_interval() -> float:
    """Seconds between two lines in a log: PEA_STAGE_PROGRESS_INTERVAL, default 5."""
    text = os.environ.get(INTERVAL_VARIABLE, "").strip()
    if not text:
        return LINE_INTERVAL_S
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"{INTERVAL_VARIABLE}={text!r} is invalid: expected a number of "
                         "seconds > 0")
    return value


def _isatty(stream) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):  # no isatty, or a closed stream
        return False


_WARNED: set[str] = set()


class Progress:
    """Progress of one piece of work, counted in ``unit`` (samples, bytes, …).

    ``total`` may be None (unknown) and set later with :meth:`set_total`.
    ``time_total_s`` is the simulated (experiment) time the work covers, shown as
    ``{time_label} done/total s``; :meth:`note` adds free text (e.g. "3/46 runs").
    """

    def __init__(self, desc: str, total: float | None = None, *, unit: str = "samples",
                 time_total_s: float | None = None, time_label: str = "t =",
                 stream=None, interval: float | None = None, delay: float = 0.0,
                 leave: bool = True, mode: str | None = None) -> None:
        self.desc = desc
        self.unit = " " + unit if unit else ""
        self.stream = stream if stream is not None else sys.stderr
        if mode is None:
            try:
                mode = display_mode(self.stream)
            except ValueError as error:  # a bad setting: say so (once), use the default
                self._warn(f"{error}; using auto")
                mode = "bar" if _isatty(self.stream) else "lines"
        if interval is None:
            try:
                interval = line_interval()
            except ValueError as error:
                self._warn(f"{error}; using {LINE_INTERVAL_S:g}")
                interval = LINE_INTERVAL_S
        if mode not in MODES[1:]:
            raise ValueError(f"mode {mode!r} is invalid: expected one of {', '.join(MODES[1:])}")
        if not interval > 0:
            raise ValueError(f"interval must be > 0 s, found {interval}")
        self.mode = mode
        self.interval = float(interval)
        self.delay = float(delay)
        self.time_label = time_label
        self._total = total
        self._time_total = time_total_s
        self._n = 0
        self._time = None
        self._note = ""
        self._lock = threading.RLock()
        self._start = time.monotonic()
        self._history: collections.deque = collections.deque([(self._start, 0)])  # (wall s, n)
        self._closed = False
        self._stop = threading.Event()
        self._lines = 0  # lines printed (lines mode)
        self._bar = None
        # k/M prefixes for big counts (samples, bytes); whole numbers for small ones
        # (trials, chunks), which unit_scale would write as "52.0"
        self._scale = total is None or total >= 1000
        if self.mode == "bar":
            self._bar = _bar_class()(
                self._rate,
                total=total, desc=desc, unit=self.unit, unit_scale=self._scale, file=self.stream,
                mininterval=BAR_REFRESH_S, delay=max(self.delay, 1e-6), leave=leave,
                ncols=_terminal_size(self.stream)[0], nrows=_terminal_size(self.stream)[1],
                bar_format="{desc}: {percentage:3.0f}%|{bar:10}| {n_fmt}/{total_fmt}, {rate_fmt}, "
                           "ETA {remaining}{postfix}")
        if self.mode != "off":
            self._thread = threading.Thread(target=self._heartbeat, daemon=True,
                                            name=f"progress {desc}")
            self._thread.start()

    def _warn(self, text: str) -> None:
        if text not in _WARNED:
            _WARNED.add(text)
            self.stream.write(f"progress: {text}\n")

    # -- the work reports -----------------------------------------------------------
    def update(self, n: float = 0, *, time_s: float | None = None) -> None:
        """Add ``n`` units done and ``time_s`` simulated seconds covered."""
        with self._lock:
            self._n += n
            if time_s is not None:
                self._time = (self._time or 0.0) + time_s
            self._advance(n)

    def set(self, n: float, *, time_s: float | None = None) -> None:
        """Set the units done (absolute) and the simulated time reached."""
        with self._lock:
            step = n - self._n
            self._n = n
            if time_s is not None:
                self._time = time_s
            self._advance(step)

    def start_at(self, n: float, *, time_s: float | None = None) -> None:
        """The work is at ``n`` now; what was done before is not counted in the rate
        (a follower that joins work under way)."""
        with self._lock:
            self._history.clear()
            self.set(n, time_s=time_s)

    def set_total(self, total: float | None, time_total_s: float | None = None) -> None:
        with self._lock:
            self._total = total
            if time_total_s is not None:
                self._time_total = time_total_s
            if self._bar is not None:
                self._bar.total = total
                self._bar.set_postfix_str(self._postfix(), refresh=False)

    def note(self, text: str) -> None:
        """Free text after the figures (a stage, a count of runs, …)."""
        with self._lock:
            self._note = text
            if self._bar is not None:
                self._bar.set_postfix_str(self._postfix(), refresh=False)

    def _advance(self, step: float) -> None:  # under the lock
        now = time.monotonic()
        self._history.append((now, self._n))
        while len(self._history) > 2 and now - self._history[0][0] > RATE_WINDOW_S:
            self._history.popleft()
        if self._bar is not None:
            self._bar.set_postfix_str(self._postfix(), refresh=False)
            self._bar.update(step)

    # -- the display --------------------------------------------------------------
    def _postfix(self) -> str:
        parts = []
        if self._time is not None or self._time_total is not None:
            done = "?" if self._time is None else f"{self._time:.4g}"
            of = f"/{self._time_total:.4g}" if self._time_total is not None else ""
            parts.append(f"{self.time_label} {done}{of} s")
        if self._note:
            parts.append(self._note)
        return ", ".join(parts)

    def _rate(self) -> float:
        """Units per wall second between the reports of the last RATE_WINDOW_S; 0
        (shown as "?", as the ETA) before there are two. Lock-free: tqdm calls it
        inside its own lock."""
        try:
            (t0, n0), (t1, n1) = self._history[0], self._history[-1]
        except IndexError:  # being restarted by start_at
            return 0.0
        return (n1 - n0) / (t1 - t0) if t1 > t0 and n1 > n0 else 0.0

    def line(self) -> str:
        """The current state as one line (what a log gets)."""
        from tqdm import tqdm

        with self._lock:
            total, n = self._total, self._n
            if total is not None and n > total:
                total = n
            fmt = "{desc}: " + ("{n_fmt}" if n else "0")  # tqdm writes 0 as "0.00"
            fmt += "/{total_fmt}{unit} ({percentage:.0f} %)" if total else "{unit}"
            fmt += "{postfix}, {rate_fmt}, elapsed {elapsed}"
            if total:
                fmt += ", ETA {remaining}"
            return tqdm.format_meter(
                n, total, time.monotonic() - self._start, prefix=self.desc, unit=self.unit,
                unit_scale=self._scale, rate=self._rate(), bar_format=fmt, postfix=self._postfix())

    def _due(self) -> bool:
        return time.monotonic() - self._start >= self.delay

    def _print_line(self) -> None:
        text = self.line()
        try:
            self.stream.write(text + "\n")
            self.stream.flush()
        except (OSError, ValueError):  # the reader went away: stop displaying
            self._stop.set()
            return
        self._lines += 1

    def _heartbeat(self) -> None:
        period = self.interval if self.mode == "lines" else 1.0
        while not self._stop.wait(period):
            if not self._due():
                continue
            if self.mode == "lines":
                self._print_line()
            elif self._bar is not None:
                with self._lock:
                    self._bar.refresh()  # the elapsed time moves even when n does not

    def close(self) -> None:
        """Stop; a log that got lines gets a last one (work shorter than the interval,
        or than the delay, stays silent)."""
        if self._closed:
            return
        self._closed = True
        self._stop.set()
        if self.mode != "off":
            self._thread.join(2.0)
        if self.mode == "lines" and self._lines:
            self._print_line()
        elif self._bar is not None:
            with self._lock:
                self._bar.set_postfix_str(self._postfix(), refresh=False)
                self._bar.close()

    def __enter__(self) -> "Progress":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _bar_class():
    """A tqdm bar whose rate (and so ETA) is :meth:`Progress._rate`, the same as the
    lines'; made on first use so that importing this module does not import tqdm."""
    global _Bar
    if _Bar is None:
        from tqdm import tqdm

        class Bar(tqdm):
            def __init__(self, rate, *args, **kwargs) -> None:
                self._rate_of = rate
                super().__init__(*args, **kwargs)

            @property
            def format_dict(self):
                # the terminal's size at each refresh; a pseudo-terminal that reports
                # 0 x 0 (script(1) without a terminal) gets 80 x 24, not a blank bar
                self.ncols, self.nrows = _terminal_size(self.fp)
                values = super().format_dict
                if getattr(self, "_rate_of", None) is not None:
                    values["rate"] = self._rate_of()
                if not values["n"]:  # tqdm writes 0 as "0.00"
                    values["bar_format"] = values["bar_format"].replace("{n_fmt}", "0")
                return values

        _Bar = Bar
    return _Bar


_Bar = None


def _terminal_size(stream) -> tuple[int, int]:
    try:
        columns, lines = os.get_terminal_size(stream.fileno())
    except (AttributeError, OSError, ValueError):
        columns = lines = 0
    return (columns if columns > 0 else 80), (lines if lines > 0 else 24)


# -- following a node's log (scripts/run_experiment.sh) ------------------------------
class LogFollower:
    """Reads a growing log file line by line (the file may not exist yet)."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self._handle = None
        self._partial = ""

    def lines(self) -> list[str]:
        if self._handle is None:
            try:
                self._handle = open(self.path, encoding="utf-8", errors="replace")  # noqa: SIM115
            except FileNotFoundError:
                return []
        text = self._partial + self._handle.read()
        lines = text.split("\n")
        self._partial = lines.pop()
        return lines

    def close(self) -> None:
        if self._handle is not None:
            self._handle.close()


def follow(log: Path, desc: str, *, poll: float = 0.2, interval: float | None = None) -> int:
    """Show the progress lines of ``log`` until SIGTERM/SIGINT arrives or the parent
    process goes away; then read the rest of the log and print the last state. After
    the node's "experiment done" it shows 100 % and "done" (and, in a log, goes on
    with a line every interval while the run is being closed)."""
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    parent = os.getppid()
    follower = LogFollower(log)
    progress = Progress(desc, None, interval=interval)
    progress.note("waiting for the first sample")
    last = None
    try:
        while True:
            finished = stop.wait(poll) or os.getppid() != parent
            lines = follower.lines()
            reports = [p for p in map(parse_progress_line, lines) if p is not None]
            if reports:  # the latest of what arrived since the last poll
                done, total, t, end = reports[-1]
                if last is None:
                    progress.set_total(total, end)
                    progress.note("")
                    progress.start_at(done, time_s=t)
                else:
                    progress.set(done, time_s=t)
                last = reports[-1]
            if last is not None and any(DONE_LINE.search(line) for line in lines):
                progress.set(last[1], time_s=last[3])
                progress.note("done")
            if finished:
                return 0
    finally:
        progress.close()
        follower.close()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m pea_stage.progress",
                                     description="Progress display of a node's log.")
    commands = parser.add_subparsers(dest="command", required=True)
    follow_parser = commands.add_parser("follow", help="show the progress lines of LOG on stderr")
    follow_parser.add_argument("log", type=Path)
    follow_parser.add_argument("--desc", default="run", help="label of the display")
    follow_parser.add_argument("--interval", type=float, default=None,
                               help="seconds between two lines in a log (not a terminal); "
                                    f"default: ${INTERVAL_VARIABLE}, else {LINE_INTERVAL_S:g}")
    args = parser.parse_args(argv)
    if args.interval is not None and not args.interval > 0:
        print(f"progress: --interval must be > 0, found {args.interval}", file=sys.stderr)
        return 2
    return follow(args.log, args.desc, interval=args.interval)


if __name__ == "__main__":
    sys.exit(main())
