"""The opt-in 0.25 s announcement profile (issue 34, point 1).

Announcing every 0.25 s let 20 of 20 fresh participants see the running lockstep graph
within 2 s (scripts/discovery_check.py, at most 0.80 s beside a CPU hog), against 14-17
of 20 on Fast DDS' defaults. It is off by default: with it, Fast DDS 3.2.2 deadlocked a
node (its announcement timer against a receive thread removing a remote endpoint) in 2 of
388 runs of a 3-node experiment and in 1 of 9 CI runs (docs/ros_interface.md), so the
twenty-participant check is the script's, not a CI test. This test checks the profile
is written only when asked for and never over a profile the user chose.
"""

from pea_stage.nodes import discovery


def test_prompt_announcements_writes_the_profile_unless_one_was_chosen(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    environ = {}
    assert discovery.prompt_announcements(environ, tmp_path) == "" and environ == {}  # off
    environ = {discovery.OPT_IN_VAR: "1"}
    path = discovery.prompt_announcements(environ, tmp_path)
    assert environ[discovery.PROFILES_VAR] == path
    text = open(path).read()
    assert "<nanosec>250000000</nanosec></leaseAnnouncement>" in text
    assert discovery.prompt_announcements(environ, tmp_path) == ""  # now chosen: kept
    for chosen in ({"FASTDDS_DEFAULT_PROFILES_FILE": "/x.xml"},
                   {"FASTRTPS_DEFAULT_PROFILES_FILE": "/x.xml"},
                   {"RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp"}):
        environ = dict(chosen, **{discovery.OPT_IN_VAR: "1"})
        assert discovery.prompt_announcements(environ, tmp_path) == ""
        assert environ == dict(chosen, **{discovery.OPT_IN_VAR: "1"})
    (tmp_path / "DEFAULT_FASTDDS_PROFILES.xml").write_text("<profiles/>")
    environ = {discovery.OPT_IN_VAR: "1"}
    assert discovery.prompt_announcements(environ, tmp_path) == ""
    assert environ == {discovery.OPT_IN_VAR: "1"}
