"""The recorder killed with SIGKILL beside a 2 kHz measured_state stream (the
recorder's default flush_period, 0.1 s): the bag keeps all it had received but at most
the last 0.2 s, loses at most 1.5 s of the stream, and stays readable
(scripts/bench_recorder_kill.py, 3 kills).

Two losses, from the newest kept message: to the kill, by the recorder's own receive
time (the bag's log time), which is what the flush period bounds; and to the newest
message the publisher had sent at the kill, by publication stamp, which also counts
what the recorder had not yet received (behind the stream when its CPU is taken by
other work: it runs at nice 0 here, as any user's would, so the bounds hold without the
privilege a nice raise needs). The kill comes once the recorder is receiving, so no
start-up time is in it and no margin is added for one.

Measured here (scripts/bench_recorder_kill.py's kill_trials, 20 kills each, the
machine's load average 9–11 from its other users): by receive time at most 0.0995 s
at nice −10, 0.0987 s at nice 0 beside a CPU hog (the flush period); of the stream at
most 0.10 s at nice −10, 0.43 s at nice 0, 0.64 s at nice 0 beside a CPU hog (median
0.07 s). The bounds: 2× the worst by receive time (the flush period, and as much again
for a recorder descheduled just before the kill), 2.3× the worst of the stream.
"""


import pytest

import nodes_support  # noqa: F401 - this process's own ROS domain, localhost discovery
from nodes_support import script_module

pytestmark = pytest.mark.wall_clock  # never beside another wall-clock test (conftest.py)

FLUSH_PERIOD_S = 0.1  # the recorder's default (params.py)
RECEIVED_LOST_AT_MOST_S = 0.2  # measured at most 0.0995 s (module text)
STREAM_LOST_AT_MOST_S = 1.5  # measured at most 0.64 s at nice 0 beside a CPU hog


def _bench():
    return script_module("bench_recorder_kill")


def test_a_recorder_killed_with_sigkill_keeps_what_it_received_but_0_2_s_and_its_bag_reads(
        tmp_path):
    from pea_stage.params import defaults

    assert defaults("recorder")["flush_period"] == FLUSH_PERIOD_S
    results = _bench().kill_trials(3, tmp_path, rate=2000.0, seed=7)  # nice 0
    assert len(results) == 3
    for r in results:
        assert r["package_reader"] == "opens", r
        assert not r["complete"]  # no footer: the recorder never closed the bag
        assert r["messages"] > 0
        assert 0 <= r["receive_lag_s"] <= RECEIVED_LOST_AT_MOST_S, r
        assert 0 <= r["lost_s"] <= STREAM_LOST_AT_MOST_S, r
        # what the package's reader recovers, rewritten closed, rosbags reads whole
        assert r["rewritten_messages"] == r["messages"]
        assert r["rosbags_rewritten"] == {"Reader": f"{r['messages']} messages",
                                          "AnyReader": f"{r['messages']} messages"}, r
