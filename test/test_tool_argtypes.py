"""The argument types the tools share (pea_stage.tools.argtypes): what each accepts, what
it refuses and the message; the overwrite refusal; the tools that use them exit 2."""

import argparse

import pytest

from pea_stage.tools import argtypes, gcs_emulator, simulate


@pytest.mark.parametrize("kind, text, value", [
    (argtypes.positive_int, "3", 3),
    (argtypes.non_negative_int, "0", 0),
    (argtypes.control_rate, "1000", 1000.0),
    (argtypes.duration_s, "0.25", 0.25),
    (argtypes.positive_float, "2e3", 2000.0),
    (argtypes.tcp_port, "0", 0),
    (argtypes.tcp_port, "65535", 65535),
])
def test_a_valid_value_is_converted(kind, text, value):
    assert kind(text) == value and type(kind(text)) is type(value)


@pytest.mark.parametrize("kind, text, message", [
    (argtypes.positive_int, "0", "expected an integer >= 1, found '0'"),
    (argtypes.positive_int, "1.5", "expected an integer >= 1, found '1.5'"),
    (argtypes.non_negative_int, "-1", "expected an integer >= 0, found '-1'"),
    (argtypes.control_rate, "500", "expected one of 10000, 1000, 20000 Hz, found '500'"),
    (argtypes.control_rate, "fast", "expected one of 10000, 1000, 20000 Hz, found 'fast'"),
    (argtypes.duration_s, "0", "expected a duration > 0 s, found '0'"),
    (argtypes.duration_s, "nan", "expected a duration > 0 s, found 'nan'"),
    (argtypes.positive_float, "inf", "expected a number > 0, found 'inf'"),
    (argtypes.positive_float, "-2", "expected a number > 0, found '-2'"),
    (argtypes.tcp_port, "65536", "expected a TCP port in 0..65535, found '65536'"),
])
def test_an_invalid_value_is_refused_with_what_was_expected(kind, text, message):
    with pytest.raises(argparse.ArgumentTypeError) as refused:
        kind(text)
    assert str(refused.value) == message


def test_an_existing_output_is_refused_without_force(tmp_path, capsys):
    parser = argparse.ArgumentParser(prog="tool")
    absent, present = tmp_path / "a.json", tmp_path / "b.json"
    present.write_text("{}")
    argtypes.refuse_overwrite(parser, [absent], force=False)
    argtypes.refuse_overwrite(parser, [absent, present], force=True)
    with pytest.raises(SystemExit) as stop:
        argtypes.refuse_overwrite(parser, [absent, present], force=False, choose="--out")
    assert stop.value.code == 2
    assert f"{present} exists: pass --force to overwrite it (or choose another --out)" in \
        capsys.readouterr().err


def test_a_stage_that_cannot_load_exits_2_naming_the_flag(capsys):
    parser = argparse.ArgumentParser(prog="tool")
    assert argtypes.stage_config(parser, "realistic").to_dict()
    with pytest.raises(SystemExit) as stop:
        argtypes.stage_config(parser, "no_such_stage", "--stages")
    assert stop.value.code == 2
    assert "--stages: unknown stage 'no_such_stage'" in capsys.readouterr().err


@pytest.mark.parametrize("main, argv, message", [
    (simulate.main, ["--jobs", "0"], "argument --jobs: expected an integer >= 1, found '0'"),
    (simulate.main, ["--rate-hz", "-1"], "argument --rate-hz: expected a number > 0"),
    (gcs_emulator.main, ["--port", "70000"], "argument --port: expected a TCP port in 0..65535"),
    (gcs_emulator.main, ["--admin-port", "-1"], "argument --admin-port: expected a TCP port"),
])
def test_the_tools_refuse_a_bad_value_before_running(main, argv, message, capsys):
    with pytest.raises(SystemExit) as stop:
        main(argv)
    assert stop.value.code == 2
    assert message in capsys.readouterr().err
