"""Streamed references into the fast loop (ROS-free): chunks mapped onto the sample
grid (interpolated, joined without a gap, late points dropped, early ones deferred
past the ring's horizon), and in a paced continuous run the hold before and between
trajectories, a dry buffer flagged and counted while the position is held, the
abandonment after the timeout and a new trajectory taken after it."""

from __future__ import annotations

import time

import numpy as np
import pytest

from pea_stage.backends.fastloop import (F_K, F_REF, F_U, F_XD, F_Y, REF_DRY, REF_HOLD,
                                         REF_TRACK, FastLoop)
from pea_stage.backends.reference_stream import ReferenceStream
from pea_stage.backends.safety_config import SafetyConfig
from pea_stage.core.model import StageModel
from pea_stage.core.position_pid import PositionPid
from pea_stage.stages import load_stage

PERIOD = 1e-4
PERIOD_NS = 100_000
SLEW = 1e4


def loop(**options) -> FastLoop:
    stage = load_stage("realistic").build(StageModel(), period=PERIOD)
    return FastLoop(PositionPid(period=PERIOD, u_min=-4.0, u_max=20.0), stage, None,
                    limits=SafetyConfig(PERIOD, -4.0, 20.0, 0.0, SLEW), x0=3.0, **options)


def chunk(first_ns, n, f, spacing_ns=PERIOD_NS):
    """n points of position f(t) (µm), spacing_ns apart, from first_ns (ns offsets)."""
    return first_ns, [(i * spacing_ns, f(first_ns + i * spacing_ns), 0.0, 0.0)
                      for i in range(n)]


def test_points_between_samples_are_interpolated_and_chunks_join_without_a_gap():
    fast = loop()
    stream = ReferenceStream(fast, lead=0)
    stream.bind(1_000_000_000)
    line = lambda t: 1e-6 * (t - 1_000_000_000)  # 1 µm per ms: linear, so exact
    start = 1_000_000_000 + 50 * PERIOD_NS + 37_000  # between samples 50 and 51
    assert stream.add(*chunk(start, 10, line)) == "new"
    assert stream.add(*chunk(start + 10 * PERIOD_NS, 10, line)) is None  # continues
    ks = np.arange(51, 70)
    np.testing.assert_array_equal(fast.ref_index[ks], ks)  # sample 60 too: no gap
    np.testing.assert_allclose(fast.ref[0, ks], ks * 0.1, atol=1e-12)
    assert fast.ref_index[50] == -1 and fast.ref_index[70] == -1
    assert stream.counts.trajectories == 1


def test_a_slower_publisher_is_interpolated_onto_every_sample():
    fast = loop()
    stream = ReferenceStream(fast, lead=0)
    stream.bind(0)
    stream.add(*chunk(0, 11, lambda t: 2e-6 * t, spacing_ns=1_000_000))  # 1 kHz points
    ks = np.arange(0, 101)
    np.testing.assert_array_equal(fast.ref_index[ks], ks)
    np.testing.assert_allclose(fast.ref[0, ks], ks * 0.2, atol=1e-9)


def test_late_points_are_dropped_and_far_ones_wait_for_the_horizon():
    fast = loop(reference_ring=4096)
    stream = ReferenceStream(fast, lead=20)
    stream.bind(0)
    fast.ctrl[0] = 1000  # the loop has written 1000 samples
    stream.add(*chunk(990 * PERIOD_NS, 40, lambda t: 1.0))
    assert stream.counts.late_samples == 30  # 990 … 1019
    assert fast.ref_index[1020 % 4096] == 1020 and fast.ref_index[1019 % 4096] != 1019
    stream.add(*chunk(1030 * PERIOD_NS, 5000, lambda t: 2.0))  # beyond 1000 + 4096 - 1024
    assert stream.pending == 1030 + 5000 - (1000 + 4096 - 1024)
    fast.ctrl[0] = 3000
    stream.service()
    assert stream.pending == 0
    assert fast.ref_index[6029 % 4096] == 6029


def test_a_trajectory_whose_first_chunk_came_late_starts_at_its_first_point_written():
    from pea_stage.backends.fastloop import C_REF_FROM, C_REF_OPEN

    fast = loop()
    stream = ReferenceStream(fast, lead=20)
    stream.bind(0)
    fast.ctrl[0] = 1000  # the loop has written 1000 samples
    assert stream.add(*chunk(500 * PERIOD_NS, 100, lambda t: 1.0)) == "new"  # all late
    assert stream.started_at is None and fast.ctrl[C_REF_OPEN] == 0
    assert stream.add(*chunk(600 * PERIOD_NS, 1000, lambda t: 1.0)) is None  # continues
    assert stream.started_at == fast.ctrl[C_REF_FROM] == 1020  # dry counts from here on
    assert fast.ctrl[C_REF_OPEN] == 1


def test_a_chunk_that_does_not_continue_starts_a_new_trajectory():
    fast = loop()
    stream = ReferenceStream(fast, lead=0)
    stream.bind(0)
    assert stream.add(*chunk(0, 10, lambda t: 1.0)) == "new"
    assert stream.add(*chunk(50 * PERIOD_NS, 10, lambda t: 1.0)) == "new"
    assert stream.counts.trajectories == 2


def _wait_for(fast, samples, stream=None, timeout=20.0):
    """Until the loop has written ``samples``, servicing ``stream`` as the node does."""
    deadline = time.monotonic() + timeout
    while fast.written < samples:
        assert time.monotonic() < deadline, f"the loop wrote {fast.written} of {samples}"
        assert fast.error is None, fast.error
        if stream is not None:
            stream.service()
        time.sleep(0.005)


@pytest.mark.wall_clock
def test_hold_track_dry_abandon_and_a_new_trajectory_in_a_paced_run():
    fast = loop(grace_s=0.02)
    stream = ReferenceStream(fast, timeout_s=0.2, lead=50)
    fast.start()
    try:
        _wait_for(fast, 1)
        stream.bind(0)  # the chunks below are stamped from sample 0
        _wait_for(fast, 1000)  # 0.1 s of hold at the first measured position
        k0 = fast.written + 500
        level = 4.0
        assert stream.add(*chunk(k0 * PERIOD_NS, 1000, lambda t: level)) == "new"
        _wait_for(fast, k0 + 1000 + 6000, stream)  # 0.1 s tracked, dry, abandoned
        assert stream.counts.abandoned == 1
        # the stalled publisher resumes where it stopped: ignored, not jumped to
        assert stream.add(*chunk((k0 + 1000) * PERIOD_NS, 100, lambda t: 9.0)) == "ignored"
        k1 = fast.written + 500
        assert stream.add(*chunk(k1 * PERIOD_NS, 1000, lambda t: 6.0)) == "new"
        _wait_for(fast, k1 + 2000, stream)
    finally:
        fast.stop()
        fast.join(5)
    records = fast.drain()
    k = records[:, F_K].astype(int)
    ref = records[:, F_REF]
    assert np.all(records[k < k0, F_REF] == REF_HOLD)
    np.testing.assert_array_equal(records[k < k0, F_XD], records[0, F_Y])  # bumpless start
    tracked = (k >= k0) & (k < k0 + 1000)
    assert np.all(ref[tracked] == REF_TRACK) and np.all(records[tracked, F_XD] == level)
    after = (k >= k0 + 1000) & (k < k1)
    grace = 200
    assert np.all(ref[after & (k <= k0 + 999 + grace)] == REF_HOLD)
    dry = after & (ref == REF_DRY)
    assert dry.any() and np.all(records[after, F_XD] == level)  # the position held
    assert fast.dry_samples == np.sum(ref == REF_DRY)  # each flagged sample counted
    assert np.all(ref[after & (k > k0 + 999 + 2000 + 1000)] == REF_HOLD)  # abandoned
    assert np.all(records[(k >= k1) & (k < k1 + 1000), F_XD] == 6.0)
    assert np.max(np.abs(np.diff(records[:, F_U]))) <= SLEW * PERIOD + 1e-9
    np.testing.assert_array_equal(k, np.arange(k.size))  # no sample lost
