"""A new participant sees the bare lockstep graph while its loop runs (issue 34).

The three bare nodes (plant, controller, trajectory: lockstep, the defaults, the step
made long enough to outlast the tries) run their loop; 20 fresh participants, one after
the other, each a new rclpy Context and node in one child process on Fast DDS'
defaults (what ``ros2 node list --no-daemon`` does: a new participant that waits for
discovery), poll
``get_node_names_and_namespaces()`` until all three are there. Each must see them
within 2 s of its node's creation (ros2cli's --spin-time counts from there too; the
creation itself is this process' CPU, up to 2.9 s at load average 10 on 2 cores).

Fast DDS announces a participant every 3 s by default, and a new one often waited for
that announcement: with the nodes on Fast DDS' defaults this test failed 14 and 9 of
20 tries (median 2.6 s and 1.9 s after the node's creation, at most 3.3 s); the nodes
now announce every 0.25 s (pea_stage.nodes.discovery.prompt_announcements): at most
0.74, 1.04 and 0.69 s in three runs at load average 10–12 on 2 shared cores, 0.82 and
0.81 s at load 2 (where the defaults still failed, at most 3.3 s); docs/ros_interface.md,
"Discovery by a new participant". The bound is the issue's 2 s, about 2× the worst
of those.
"""

import time

import pytest

from nodes_support import node_env, script_module
from pea_stage.nodes import discovery

TRIES = 20
WITHIN_S = 2.0  # issue 34: each sees all three within 2 s
GIVE_UP_S = 5.0


@pytest.mark.wall_clock  # never beside another wall-clock test (conftest.py)
def test_twenty_fresh_participants_see_the_running_lockstep_graph(tmp_path):
    check = script_module("discovery_check")
    graph = check.Graph(node_env(), tmp_path)
    try:
        graph.wait_connected(timeout=120.0)
        before = graph.samples()
        started = time.monotonic()
        # one process on Fast DDS' defaults (this one announces as the nodes do)
        results = check.probe_process(node_env(), GIVE_UP_S, count=TRIES)
        spent = time.monotonic() - started
        # a progress line comes every 2 s: wait for one after the tries
        deadline = time.monotonic() + 10.0
        while graph.samples() <= before and time.monotonic() < deadline:
            time.sleep(0.1)
        after = graph.samples()
        alive = {name: p.poll() for name, p in graph.processes.items()}
    finally:
        graph.stop()
    assert all(code is None for code in alive.values()), alive
    assert after > before, f"the loop did not run during the tries ({before} → {after})"
    late = [(k, r) for k, r in enumerate(results)
            if r["all_s"] is None or r["all_s"] - r["node_s"] > WITHIN_S]
    gaps = sorted(r["all_s"] - r["node_s"] for r in results if r["all_s"] is not None)
    print(f"{TRIES} fresh participants in {spent:.1f} s: all three seen at most "
          f"{gaps[-1] if gaps else float('nan'):.3f} s after the node's creation (median "
          f"{gaps[len(gaps) // 2] if gaps else float('nan'):.3f} s), the creation up to "
          f"{max(r['node_s'] for r in results):.3f} s")

    def shown(seconds):
        return "never" if seconds is None else f"{seconds:.3f} s"
    lines = [f"try {k}: node created {r['node_s']:.3f} s, all three {shown(r['all_s'])}, "
             f"seen {r['seen']}" for k, r in late]
    assert not late, (f"{len(late)} of {TRIES} fresh participants did not see all three "
                      f"nodes within {WITHIN_S} s of their node's creation "
                      f"({spent:.1f} s of tries):\n" + "\n".join(lines))


def test_prompt_announcements_writes_the_profile_unless_one_was_chosen(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    environ = {}
    path = discovery.prompt_announcements(environ, tmp_path)
    assert environ[discovery.PROFILES_VAR] == path
    text = open(path).read()
    assert "<nanosec>250000000</nanosec></leaseAnnouncement>" in text
    assert discovery.prompt_announcements(environ, tmp_path) == ""  # now chosen: kept
    for chosen in ({"FASTDDS_DEFAULT_PROFILES_FILE": "/x.xml"},
                   {"FASTRTPS_DEFAULT_PROFILES_FILE": "/x.xml"},
                   {"RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp"}):
        environ = dict(chosen)
        assert discovery.prompt_announcements(environ, tmp_path) == ""
        assert environ == chosen
    (tmp_path / "DEFAULT_FASTDDS_PROFILES.xml").write_text("<profiles/>")
    environ = {}
    assert discovery.prompt_announcements(environ, tmp_path) == "" and environ == {}
