"""Learning on streamed trajectories (pea_stage.backends.streamed_learning), ROS-free: a
learned file is refused for another rate or stage or without its filters; in a paced
continuous fast loop a streamed trajectory that repeats the file's scan (the learn
tool's) is checked, armed at its first sample, learned and numbered pass by pass in the
records, its error falling, and saved back to the file at its end; one of another amplitude is not learned (its samples carry no pass), one shorter
than a pass neither; the learning never runs while the loop holds."""

from __future__ import annotations

import time

import numpy as np
import pytest

from pea_stage.backends.fastloop import F_K, F_PASS, F_REF, REF_TRACK, FastLoop
from pea_stage.backends.reference_stream import ReferenceStream
from pea_stage.backends.safety_config import SafetyConfig
from pea_stage.backends.streamed_learning import StreamedLearning
from pea_stage.core.learning import store
from pea_stage.core.learning.design import LearningDesign
from pea_stage.core.model import StageModel
from pea_stage.core.reference import TriangleReference
from pea_stage.live.schemas import learning_of
from pea_stage.stages import load_stage
from pea_stage.tools import learn

PERIOD = 1e-4
PERIOD_NS = 100_000
N = 100  # a 100 Hz scan at 10 kHz
SCAN = TriangleReference(10.0, 48.0, 100.0, duration=1.0)


def learned_file(path, *, stage="realistic", rate_hz=1e4, filters=True):
    """A file for SCAN: a small P-type learning (one tap, 0.3, one sample ahead)."""
    summary = LearningDesign(period=PERIOD, q_taps=np.ones(1), f_taps=np.array([0.3]),
                             f_low=1, lead=4, align=0, cutoff_hz=5e3, gain=0.3, rho=0.7,
                             limited_by="test", frequency_hz=np.empty(0),
                             t_hat=np.empty(0, dtype=complex)).summary()
    return store.save(path, np.zeros(N), reference=store.reference_pass(SCAN, N, PERIOD),
                      rate_hz=rate_hz, stage_config=load_stage(stage), channel="reference",
                      law="pid_ff", design=summary, rmse_per_pass=[1.0, 0.5], status={},
                      filters={"q_taps": np.ones(1), "f_taps": np.array([0.3])} if filters
                      else None)


def test_a_file_for_another_rate_or_stage_or_without_its_filters_is_refused(tmp_path):
    realistic = load_stage("realistic")
    with pytest.raises(store.LearnedFileRefused, match="rate_hz"):
        StreamedLearning.open(learned_file(tmp_path / "a.npz", rate_hz=2e4), rate_hz=1e4,
                              stage_config=realistic)
    with pytest.raises(store.LearnedFileRefused, match="sensor.delay_samples"):
        StreamedLearning.open(learned_file(tmp_path / "b.npz", stage="realistic_delay_3"),
                              rate_hz=1e4, stage_config=realistic)
    with pytest.raises(store.LearnedFileRefused, match="q_taps"):
        StreamedLearning.open(learned_file(tmp_path / "c.npz", filters=False), rate_hz=1e4,
                              stage_config=realistic)


def _points(reference, samples, k0=0):
    return [(i * PERIOD_NS, *tuple(reference.sample((k0 + i) * PERIOD))) for i in range(samples)]


def _wait_for(loop, k, timeout=20.0):
    deadline = time.monotonic() + timeout
    while loop.written < k:
        assert time.monotonic() < deadline and not loop.done, f"the loop is at {loop.written}"
        time.sleep(0.005)


def test_a_repeated_scan_is_learned_pass_by_pass_and_others_are_not(tmp_path):
    path = tmp_path / "scan.npz"  # the learn tool's design, 3 passes offline
    assert learn.main(["--triangle", str(SCAN.low), str(SCAN.high), str(SCAN.frequency_hz),
                       "--passes", "3", "--file", str(path)]) == 0
    before, _, kept = store.read(path)
    config = load_stage("realistic")
    learning = StreamedLearning.open(path, rate_hz=1e4, stage_config=config)
    law = learn.build_law("robust_ntsmc", config)
    fast = FastLoop(law, config.build(StageModel(), period=PERIOD), None,
                    limits=SafetyConfig(PERIOD, law.u_min, law.u_max, 0.0,
                                        law.max_step / PERIOD), x0=SCAN.low,
                    learning=learning.tables)
    fast.stop_learning()
    learning.attach(fast)
    stream = ReferenceStream(fast, lead=20)
    stream.watch = learning
    fast.start()
    try:
        _wait_for(fast, 1)
        stream.bind(0)
        k0 = fast.written + 2000
        stream.add(k0 * PERIOD_NS, _points(SCAN, 10 * N))  # ten passes, 0.2 s ahead
        assert learning.state == "learning" and fast.learning_from == k0
        _wait_for(fast, k0 + 10 * N + 500)
        stream.end((k0 + 10 * N - 1) * PERIOD_NS)
        assert learning.state == "done" and learning.saved == 1
        done = learning.diagnostics()
        other = TriangleReference(10.0, 40.0, 100.0)
        k1 = fast.written + 2000
        stream.add(k1 * PERIOD_NS, _points(other, 5 * N))
        assert learning.state == "differs" and "sample" in learning.detail
        _wait_for(fast, k1 + 5 * N + 200)
        stream.end((k1 + 5 * N - 1) * PERIOD_NS)
        k2 = fast.written + 2000
        stream.add(k2 * PERIOD_NS, _points(SCAN, N // 2))
        stream.end((k2 + N // 2 - 1) * PERIOD_NS)
        assert learning.state == "too short"
        _wait_for(fast, k2 + N)
    finally:
        fast.stop()
        fast.join(5)
    records = fast.drain()
    k, passes = records[:, F_K].astype(int), records[:, F_PASS]
    scan = (k >= k0) & (k < k0 + 10 * N)
    np.testing.assert_array_equal(passes[scan], (k[scan] - k0) // N)  # numbered by pass
    assert np.all(passes[~scan] == -1)  # held, the other scan, the short one: no learning
    assert np.all(records[scan, F_REF] == REF_TRACK)
    assert learning.tables.status()["passes"] == 10
    learned, _, meta = store.read(path)
    rmse = learning.pass_rmse_um()
    assert len(rmse) == 10 and meta["rmse_per_pass"] == kept["rmse_per_pass"] + rmse
    assert rmse[-1] < 0.3 * rmse[0], rmse  # measured: 0.92 → 0.081 µm (the kernel's error)
    assert not np.array_equal(learned, before)  # the new pass kept
    status = learning.status()
    assert status["learned_trajectories_total"] == 1 and status["trajectories_total"] == 3
    # what /diagnostics carries of it, and the live view's learning channel from that
    level, message, pairs = done
    assert level == "ok" and message.startswith("learning done: 10 passes"), message
    live = learning_of({"name": "/stage: learning", "values": [
        {"key": k, "value": v} for k, v in pairs]}, 0)
    assert live["state"] == "done" and live["passes"] == 10 and live["frozen"] is False
    assert live["last_rmse_um"] == pytest.approx(rmse[-1], rel=1e-5)
    assert learning.diagnostics()[:2] == ("warn", "learning too short")  # the last one's
    assert learning_of({"name": "/stage: fast loop", "values": []}, 0) is None
