"""`metrics BAG --html OUT.html`: one self-contained page, rendered in headless
Chromium (selenium + chromedriver): the tables and every figure non-empty.

The bag is the fast loop's, made offline: the stage node's law, stage and complex
signal run unpaced (FastLoop(paced=False), no clock, no ROS), its records written
as the stage node publishes them (samples, /diagnostics, the stage's parameters).
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from nodes_support import ROOT, node_env, script_module
from pea_stage.backends.fastloop import FastLoop, SafetyLimits
from pea_stage.core.laws import build_law
from pea_stage.core.model import StageModel
from pea_stage.nodes.trajectory import build_reference
from pea_stage.params import defaults
from pea_stage.recording.writer import TYPESTORE, BagWriter
from pea_stage.stages import load_stage

pytestmark = pytest.mark.wall_clock  # never beside another wall-clock test (conftest.py)

CHROMIUM, CHROMEDRIVER = Path("/usr/bin/chromium"), Path("/usr/bin/chromedriver")
FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync")
DURATION = 0.4  # s of the complex signal at 10 kHz
PER_MESSAGE = 100
T = TYPESTORE.types


def fast_loop_records(config: dict) -> np.ndarray:
    period = 1.0 / config["rate_hz"]
    loop = FastLoop(build_law(config), load_stage(config["stage"]).build(StageModel(), period=period),
                    build_reference(config), paced=False,
                    limits=SafetyLimits(config["u_min"], config["u_max"], config["slew_rate"]),
                    x0=config["initial_position_um"], v0=config["initial_velocity_um_s"])
    return loop.run().drain()


def _diagnostics(ns: int, level: int, values: dict) -> bytes:
    status = T["diagnostic_msgs/msg/DiagnosticStatus"](
        level=level, name="/stage: fast loop", message="fast loop robust_ntsmc at 10000 Hz",
        hardware_id="stage_x",
        values=[T["diagnostic_msgs/msg/KeyValue"](key=k, value=f"{v:.6g}")
                for k, v in values.items()])
    message = T["diagnostic_msgs/msg/DiagnosticArray"](
        header=T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](
            sec=ns // 10**9, nanosec=ns % 10**9), frame_id=""), status=[status])
    return TYPESTORE.serialize_cdr(message, "diagnostic_msgs/msg/DiagnosticArray")


def _samples(block: np.ndarray) -> bytes:
    from pea_stage.nodes.stage import _SI_SCALE, SAMPLE_FIELDS

    rows, columns = block.shape
    dim = T["std_msgs/msg/MultiArrayDimension"]
    message = T["std_msgs/msg/Float64MultiArray"](
        layout=T["std_msgs/msg/MultiArrayLayout"](dim=[
            dim(label="samples", size=rows, stride=rows * columns),
            dim(label=",".join(SAMPLE_FIELDS), size=columns, stride=columns)], data_offset=0),
        data=(block * _SI_SCALE).ravel())
    return TYPESTORE.serialize_cdr(message, "std_msgs/msg/Float64MultiArray")


@pytest.fixture(scope="module")
def fast_bag(tmp_path_factory) -> Path:
    params = script_module("bench_fastloop").stage_parameters(DURATION, 10_000.0, 0)
    config = defaults("stage") | params
    records = fast_loop_records(config)
    path = tmp_path_factory.mktemp("html") / "bag"
    custom = {"pea_stage.version": "0.1.0", "pea_stage.description": "offline fast loop",
              "parameters:/stage": json.dumps({k: json.dumps(v) for k, v in config.items()})}
    start = 1_000_000_000
    with BagWriter(path, custom_data=custom) as writer:
        samples = writer.add_connection("/samples", "std_msgs/msg/Float64MultiArray")
        diagnostics = writer.add_connection("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray")
        for first in range(0, records.shape[0], PER_MESSAGE):
            block = records[first:first + PER_MESSAGE]
            ns = start + int(first * 1e5)
            writer.write(samples, ns, _samples(block))
            if first % 1000 == 0:  # every 0.1 s; an error status in the middle
                level = 2 if first == 2000 else 0
                writer.write(diagnostics, ns, _diagnostics(ns, level, {
                    "target_rate_hz": 1e4, "achieved_rate_hz": 1e4 - first * 1e-3,
                    "lateness_us_p99": 5.0 + first * 1e-3}))
    return path


def test_the_html_report_is_one_self_contained_page(fast_bag, tmp_path):
    out = tmp_path / "report.html"
    result = subprocess.run([sys.executable, "-m", "pea_stage.tools.metrics", str(fast_bag),
                             "--html", str(out)], cwd=ROOT, capture_output=True, text=True,
                            timeout=300, env=dict(node_env(), PEA_STAGE_PROGRESS="off"))
    assert result.returncode == 0, result.stderr
    assert "tracking run, 4001 samples" in result.stdout  # the text table is still printed
    page = out.read_text()
    # self-contained: nothing loaded from elsewhere
    assert not re.search(r"""(src|href)=["'](?!data:)""", page), "a reference outside the page"
    assert page.count("data:image/png;base64,") >= 7
    for heading in ("tracking (published: the complex signal)", "control signal", "loop timing",
                    "parameters of /stage", "versions", "safety state changes"):
        assert heading in page, heading
    assert "0.2208" in page  # the published RMSE beside the run's
    assert "e2 from the derivative of e1" in page  # position only


@pytest.mark.skipif(not (CHROMIUM.exists() and CHROMEDRIVER.exists()),
                    reason="no chromium / chromedriver (make browser installs them)")
def test_the_html_report_renders_in_headless_chromium(fast_bag, tmp_path):
    webdriver = pytest.importorskip("selenium.webdriver")
    from selenium.webdriver.chrome.service import Service

    out = tmp_path / "report.html"
    from pea_stage.recording.runs import load_run
    from pea_stage.analysis.report import report
    from pea_stage.tools.html_report import write_html_report

    run = load_run(fast_bag)
    write_html_report(out, run, report(run))
    options = webdriver.ChromeOptions()
    options.binary_location = str(CHROMIUM)
    for flag in FLAGS + (f"--user-data-dir={tmp_path / 'profile'}", "--window-size=1100,900"):
        options.add_argument(flag)
    driver = webdriver.Chrome(service=Service(str(CHROMEDRIVER)), options=options)
    try:
        driver.get(out.as_uri())
        tables = driver.execute_script(
            "return Array.from(document.querySelectorAll('table'), t => t.tBodies[0].rows.length)")
        images = driver.execute_script(
            "return Array.from(document.images, i => [i.complete, i.naturalWidth, i.naturalHeight])")
        shot = driver.get_screenshot_as_png()
    finally:
        driver.quit()
        shutil.rmtree(tmp_path / "profile", ignore_errors=True)
    assert len(tables) >= 2 and all(rows > 0 for rows in tables), tables
    assert len(images) >= 5, images
    assert all(done and width > 0 and height > 0 for done, width, height in images), images
    assert shot[:8] == b"\x89PNG\r\n\x1a\n" and len(shot) > 10_000


def test_a_lockstep_bag_with_velocity_gets_its_measured_phase_plane(tmp_path):
    from test_recording import write_run

    from pea_stage.analysis.report import report
    from pea_stage.recording.runs import load_run
    from pea_stage.tools.html_report import write_html_report

    write_run(tmp_path / "bag")  # measured_state with velocity, command, controller_state
    run = load_run(tmp_path / "bag")
    page = write_html_report(tmp_path / "report.html", run, report(run)).read_text()
    assert "step response" in page and page.count("data:image/png;base64,") >= 5
    assert "phase plane (e1, e2)</figcaption>" in page  # e2 measured, not derived
    assert "parameters of" not in page  # none recorded: no such table
