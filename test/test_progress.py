"""Progress displays (pea_stage.progress): lines in a log, a tqdm bar on a terminal,
the follower of a node's log, and the simulate tool's progress on a pipe."""

import io
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from pea_stage.progress import (Progress, display_mode, parse_progress_line,
                                progress_line)

ROOT = Path(__file__).resolve().parents[1]
LINE = re.compile(r"^demo: (?P<n>[\d.]+k?)/(?P<total>[\d.]+k?) samples \((?P<pct>\d+) %\), "
                  r"t = (?P<t>[\d.]+|\?)/10 s, .* samples/s, elapsed \d\d:\d\d, ETA (\d\d:\d\d|\?)$")


def env(**extra):
    values = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    values.pop("PEA_STAGE_PROGRESS", None)
    values.update(extra)
    return values


def wait_until(predicate, timeout=60.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.02)
    return predicate()


def test_a_log_gets_plain_lines_with_done_total_time_rate_and_eta():
    stream = io.StringIO()
    with Progress("demo", 1000, time_total_s=10.0, stream=stream, interval=0.05,
                  mode="lines") as progress:
        progress.update(100, time_s=1.0)
        progress.update(200, time_s=2.0)
        # printed without further reports: a line every interval, whatever the work does
        assert wait_until(lambda: "300/1.00k samples (30 %), t = 3/10 s" in stream.getvalue())
        progress.update(700, time_s=7.0)
    text = stream.getvalue()
    assert "\r" not in text and text.endswith("\n")
    lines = text.splitlines()
    assert all(LINE.match(line) for line in lines), lines
    middle = next(line for line in lines if "300/1.00k samples" in line)
    assert re.search(r", \d+(\.\d+)?[kMG]? samples/s, .*, ETA \d\d:\d\d$", middle)  # measured
    last = LINE.match(lines[-1])
    assert (last["n"], last["pct"], last["t"]) == ("1.00k", "100", "10")


def test_a_terminal_gets_a_tqdm_bar_and_off_shows_nothing():
    stream = io.StringIO()
    with Progress("demo", 1000, time_total_s=10.0, stream=stream, mode="bar") as progress:
        for _ in range(10):
            progress.update(100, time_s=1.0)
            time.sleep(0.03)
    text = stream.getvalue()
    assert "\r" in text and "|" in text
    assert "1.00k/1.00k" in text and "t = 10/10 s" in text and "100%" in text
    quiet = io.StringIO()
    with Progress("demo", 10, stream=quiet, mode="off") as progress:
        progress.update(10)
    assert quiet.getvalue() == ""


def test_work_shorter_than_the_delay_or_the_interval_prints_nothing():
    for options in ({"delay": 3600.0, "interval": 0.01}, {"interval": 3600.0}):
        stream = io.StringIO()
        with Progress("demo", 10, stream=stream, mode="lines", **options) as progress:
            progress.update(10)
            time.sleep(0.05)
        assert stream.getvalue() == ""


def test_the_mode_follows_the_stream_and_the_environment(monkeypatch):
    monkeypatch.delenv("PEA_STAGE_PROGRESS", raising=False)
    assert display_mode(io.StringIO()) == "lines"
    primary, secondary = os.openpty()
    try:
        with os.fdopen(secondary, "w", closefd=False) as terminal:
            assert display_mode(terminal) == "bar"
            monkeypatch.setenv("PEA_STAGE_PROGRESS", "lines")
            assert display_mode(terminal) == "lines"
    finally:
        os.close(primary)
        os.close(secondary)
    monkeypatch.setenv("PEA_STAGE_PROGRESS", "loud")
    with pytest.raises(ValueError, match=r"PEA_STAGE_PROGRESS='loud' is invalid: expected one of "
                                         r"auto, bar, lines, off"):
        display_mode(io.StringIO())


def test_a_bad_setting_is_said_once_and_the_default_used(monkeypatch):
    monkeypatch.setenv("PEA_STAGE_PROGRESS", "sometimes")
    monkeypatch.setenv("PEA_STAGE_PROGRESS_INTERVAL", "0.05")
    stream = io.StringIO()
    for _ in range(2):
        with Progress("demo", 10, stream=stream) as progress:
            progress.update(10)
            printed = stream.getvalue().count("demo: ")
            assert wait_until(lambda: stream.getvalue().count("demo: ") > printed)
    lines = stream.getvalue().splitlines()
    assert lines[0] == ("progress: PEA_STAGE_PROGRESS='sometimes' is invalid: expected one of "
                        "auto, bar, lines, off; using auto")
    # said once; then the lines of the default for a StringIO (no terminal)
    assert all(line.startswith("demo: 10/10 samples (100 %)") for line in lines[1:])
    monkeypatch.setenv("PEA_STAGE_PROGRESS_INTERVAL", "soon")
    other = io.StringIO()
    assert Progress("demo", 10, stream=other).interval == 5.0
    assert other.getvalue() == ("progress: PEA_STAGE_PROGRESS_INTERVAL='soon' is invalid: "
                                "expected a number of seconds > 0; using 5\n")
    with pytest.raises(ValueError, match=r"interval must be > 0 s, found 0"):
        Progress("demo", 10, stream=stream, interval=0)


@given(st.integers(0, 10**9), st.integers(1, 10**9),
       st.floats(0, 1e6, allow_nan=False), st.floats(1e-3, 1e6, allow_nan=False))
def test_the_node_progress_line_parses_back(done, total, t, end):
    line = "[INFO] [1797166613.200700715] [trajectory]: " + progress_line(done, total, t, end)
    parsed = parse_progress_line(line)
    assert parsed[:2] == (done, total)
    assert parsed[2] == pytest.approx(t, abs=1e-4) and parsed[3] == pytest.approx(end, rel=1e-5)
    assert parse_progress_line("[INFO] [trajectory]: connected: step of 12 s") is None


def read_until(stream, text: str, limit: int = 10_000) -> list[str]:
    """Lines of ``stream`` up to the first that holds ``text`` (its writer prints one
    line every interval, so this returns or hits the limit)."""
    lines = []
    for _ in range(limit):
        line = stream.readline()
        if not line:
            break
        lines.append(line.rstrip("\n"))
        if text in line:
            return lines
    raise AssertionError(f"no line with {text!r} in {lines[-5:]}")


def start_follower(log, desc, interval):
    return subprocess.Popen(
        [sys.executable, "-m", "pea_stage.progress", "follow", str(log), "--desc", desc,
         "--interval", str(interval)], stderr=subprocess.PIPE, text=True, cwd=ROOT, env=env())


def test_the_follower_turns_a_node_log_into_progress_lines(tmp_path):
    log = tmp_path / "trajectory.log"
    follower = start_follower(log, "step_10", 0.1)
    try:
        # no log yet: it says it waits (a line every interval)
        lines = read_until(follower.stderr, "waiting for the first sample")
        with open(log, "w") as handle:
            for done, shown in ((1001, "1.00k/120k samples (1 %), t = 0.1/12 s"),
                                (60001, "60.0k/120k samples (50 %), t = 6/12 s")):
                handle.write("[INFO] [1.0] [trajectory]: " +
                             progress_line(done, 120001, (done - 1) * 1e-4, 12.0) + "\n")
                handle.flush()
                lines += read_until(follower.stderr, shown)
            handle.write("[INFO] [1.0] [trajectory]: experiment done at t = 13.000000000 s\n")
        # at the end of the experiment: 100 %, and lines until the script stops it
        lines += read_until(follower.stderr, "(100 %), t = 12/12 s, done")
        follower.send_signal(signal.SIGTERM)
        assert follower.wait(60) == 0
        lines += follower.stderr.read().splitlines()
    finally:
        if follower.poll() is None:
            follower.kill()
            follower.wait()
    assert lines and all(line.startswith("step_10: ") for line in lines)
    assert "\r" not in "".join(lines)
    assert lines[0].startswith("step_10: 0 samples, waiting for the first sample, ? samples/s")
    half = next(line for line in lines if "(50 %)" in line)
    assert re.search(r", \d+(\.\d+)?[kMG]? samples/s, elapsed \d\d:\d\d, ETA \d\d:\d\d$", half)
    assert lines[-1].startswith("step_10: 120k/120k samples (100 %), t = 12/12 s, done, ")
    assert lines[-1].endswith("ETA 00:00")


def test_the_follower_stops_on_sigterm_with_its_last_state(tmp_path):
    log = tmp_path / "trajectory.log"
    log.write_text("[INFO] [trajectory]: " + progress_line(5001, 20001, 0.5, 2.0) + "\n")
    follower = start_follower(log, "x", 0.1)
    try:
        read_until(follower.stderr, "x: 5.00k/20.0k samples (25 %), t = 0.5/2 s")
        follower.send_signal(signal.SIGTERM)
        assert follower.wait(30) == 0
    finally:
        if follower.poll() is None:
            follower.kill()
            follower.wait()
    rest = follower.stderr.read().splitlines()
    assert rest and rest[-1].startswith("x: 5.00k/20.0k samples (25 %), t = 0.5/2 s")


def test_simulate_shows_progress_lines_on_a_pipe(simulate_check):
    _, completed = simulate_check  # PEA_STAGE_PROGRESS_INTERVAL=0.5: lines however fast
    assert completed.returncode == 0, completed.stderr
    assert "\r" not in completed.stderr
    lines = [line for line in completed.stderr.splitlines() if line.startswith("simulate: ")]
    assert lines, completed.stderr
    pattern = re.compile(r"^simulate: [\d.]+[kM]?/(?P<total>[\d.]+M) samples \(\d+ %\), "
                         r"simulated ([\d.]+|\?)/566 s, (?P<runs>\d+)/46 runs, .* samples/s, "
                         r"elapsed \d\d:\d\d, ETA (\d\d:\d\d|\?)$")
    assert all(pattern.match(line) for line in lines), lines
    last = pattern.match(lines[-1])
    # 14 steps x 3 forms x 12 s and 4 complex runs x 15.5 s; 10 kHz or 0.2 ms RK4 steps
    assert last["runs"] == "46" and "(100 %), simulated 566/566 s" in lines[-1]
