"""The recorder killed with SIGKILL beside a 2 kHz measured_state stream (the
recorder's default flush_period, 0.1 s): the bag loses at most the last 0.15 s of the
stream and stays readable (scripts/bench_recorder_kill.py, 3 kills).

What is lost: from the newest kept message's publication stamp to that of the newest
message the publisher had sent at the kill. The kill comes once the recorder is
receiving, so no start-up time is in it and no margin is added for one. The recorder
runs at nice −10, as a recorder that must not lose data should on a loaded machine:
the flush period bounds what it has received, and a recorder starved of CPU falls
behind the stream by more than that (measured beside a CPU hog at nice 0: up to
0.55 s lost in 3 of 20 kills; scripts/bench_recorder_kill.py --recorder-nice).
"""


import pytest

import nodes_support  # noqa: F401 - this process's own ROS domain, localhost discovery
from nodes_support import script_module

pytestmark = pytest.mark.wall_clock  # never beside another wall-clock test (conftest.py)

LOST_AT_MOST_S = 0.15


def _bench():
    return script_module("bench_recorder_kill")


def test_a_recorder_killed_with_sigkill_loses_at_most_0_15_s_and_its_bag_reads(tmp_path):
    results = _bench().kill_trials(3, tmp_path, rate=2000.0, seed=7, nice=-10)
    assert len(results) == 3
    for r in results:
        assert r["package_reader"] == "opens", r
        assert not r["complete"]  # no footer: the recorder never closed the bag
        assert r["messages"] > 0
        assert 0 <= r["lost_s"] <= LOST_AT_MOST_S, r
        # what the package's reader recovers, rewritten closed, rosbags reads whole
        assert r["rewritten_messages"] == r["messages"]
        assert r["rosbags_rewritten"] == {"Reader": f"{r['messages']} messages",
                                          "AnyReader": f"{r['messages']} messages"}, r
