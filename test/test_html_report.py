"""`metrics BAG --html OUT.html`: one self-contained page, rendered in headless
Chromium (selenium + chromedriver): the tables and every figure non-empty; what ran
in its first lines, its headline the steady-state RMSE `make run` prints; the error
spectrum (its data embedded in the page); `metrics A B --html` side by side.

The bags are the fast loop's, made offline: the stage node's law, stage and complex
signal run unpaced (FastLoop(paced=False), no clock, no ROS), its records written
as the stage node publishes them (samples, /diagnostics, the stage's parameters,
the recorder's provenance). The lockstep bag's test is in test_html_lockstep.py.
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
from pea_stage.backends.fastloop import FastLoop
from pea_stage.backends.safety_config import SafetyConfig
from pea_stage.core.laws import build_law
from pea_stage.core.model import StageModel
from pea_stage.nodes.trajectory import build_reference
from pea_stage.params import defaults
from pea_stage.recording.writer import TYPESTORE, BagWriter
from pea_stage.stages import load_stage

# Not wall_clock: no bound on wall time (its waits are generous timeouts); headless
# Chromium renders one page at a time, about one core, as any other test keeps busy.

CHROMIUM, CHROMEDRIVER = Path("/usr/bin/chromium"), Path("/usr/bin/chromedriver")
FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync")
DURATION = 1.0  # s of the complex signal at 10 kHz (the steady state from 0.5 s)
PER_MESSAGE = 100
T = TYPESTORE.types


def fast_loop_records(config: dict) -> np.ndarray:
    period = 1.0 / config["rate_hz"]
    loop = FastLoop(build_law(config), load_stage(config["stage"]).build(StageModel(), period=period),
                    build_reference(config), paced=False,
                    limits=SafetyConfig(period, config["u_min"], config["u_max"],
                                        slew_rate=config["slew_rate"]),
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


def write_fast_bag(path: Path, duration: float = DURATION, **overrides) -> tuple[Path, dict]:
    """The fast loop of `make run` (scripts/bench_fastloop.py's parameters; ``overrides``:
    law, stage, …) recorded as the stage node and the recorder write it; the bag and the
    records."""
    from pea_stage.revision import recorded_provenance

    params = script_module("bench_fastloop").stage_parameters(duration, 10_000.0, 0)
    config = defaults("stage") | params | overrides
    records = fast_loop_records(config)
    custom = recorded_provenance("offline fast loop") | {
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
    from pea_stage.nodes.stage import SAMPLE_FIELDS

    return path, {name: records[:, i] for i, name in enumerate(SAMPLE_FIELDS)}


@pytest.fixture(scope="module")
def fast(tmp_path_factory) -> tuple[Path, dict]:
    return write_fast_bag(tmp_path_factory.mktemp("html") / "bag")


@pytest.fixture(scope="module")
def fast_bag(fast) -> Path:
    return fast[0]


def metrics(*args, timeout=300) -> subprocess.CompletedProcess:
    result = subprocess.run([sys.executable, "-m", "pea_stage.tools.metrics", *map(str, args)],
                            cwd=ROOT, capture_output=True, text=True, timeout=timeout,
                            env=dict(node_env(), PEA_STAGE_PROGRESS="off"))
    assert result.returncode == 0, result.stderr
    return result


def browser(tmp_path):
    webdriver = pytest.importorskip("selenium.webdriver")
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = str(CHROMIUM)
    for flag in FLAGS + (f"--user-data-dir={tmp_path / 'profile'}", "--window-size=1100,900"):
        options.add_argument(flag)
    return webdriver.Chrome(service=Service(str(CHROMEDRIVER)), options=options)


needs_browser = pytest.mark.skipif(not (CHROMIUM.exists() and CHROMEDRIVER.exists()),
                                   reason="no chromium / chromedriver (make browser installs them)")


def page_data(page: str) -> dict:
    found = re.search(r'<script type="application/json" id="report-data">(.*?)</script>', page,
                      re.S)
    assert found, "no embedded report data"
    return json.loads(found.group(1).replace("<\\/", "</"))


def test_the_html_report_is_one_self_contained_page(fast_bag, tmp_path):
    out = tmp_path / "report.html"
    result = metrics(fast_bag, "--html", out)
    assert "tracking run, 10001 samples" in result.stdout  # the text table is still printed
    assert "last 5 s" not in result.stdout  # a 1 s run: that window would be the whole run
    page = out.read_text()
    # self-contained: nothing loaded from elsewhere
    assert not re.search(r"""(src|href)=["'](?!data:)""", page), "a reference outside the page"
    assert page.count("data:image/png;base64,") >= 6
    for heading in ("what ran", "steady-state RMSE", "control signal", "loop timing",
                    "lateness histogram", "late samples in time", "amplitude spectrum",
                    "differ from the shipped ones", "parameters of /stage", "versions",
                    "safety state changes"):
        assert heading in page, heading
    # the realistic stage is not the published model: no published figures beside it
    assert "beside the published" not in page and "<th>published</th>" not in page
    assert "last 5 s" not in page and "sliding variable" not in page
    # the overrides of `make run` against the shipped stage node's file
    for name in ("initial_position_um", "reference_source", "complex.duration"):
        assert f"<td>{name}</td>" in page, name


def test_the_headline_is_the_steady_state_rmse_make_run_prints(fast, tmp_path):
    from pea_stage.analysis.steady import steady_rmse_pct

    from pea_stage.recording.reader import open_bag
    from pea_stage.recording.samples import fast_samples

    bag, _ = fast
    bench = script_module("bench_fastloop")
    # the figure make run prints: bench_fastloop.figures' rmse_pct of the bag's records
    recorded = fast_samples(open_bag(bag))
    signals = recorded["t_s"], recorded["x_m"] * 1e6, recorded["xd_m"] * 1e6
    printed = bench.figures(recorded, 1e4, 10.0)["rmse_pct"]
    assert steady_rmse_pct(*signals) == bench.rmse_pct(*signals) == printed
    report = json.loads(metrics(bag, "--format", "json").stdout)
    steady = report["windows"]["steady"]
    assert steady["rmse_pct"] == pytest.approx(printed, rel=1e-12)
    assert steady["t_start_s"] == pytest.approx(0.5) and report["windows"]["position"] == "true"
    # the whole run (transient included) is another, larger figure under its own name
    assert report["windows"]["whole"]["rmse_pct"] > 5 * steady["rmse_pct"]
    # the stage states its sensor's 1 nm RMS: the RMSE in its multiples
    assert steady["rmse_over_noise"] == pytest.approx(steady["rmse_nm"] / 1.0)
    assert report["run"]["law"] == "robust_ntsmc" and report["run"]["stage"] == "realistic"
    out = tmp_path / "report.html"
    metrics(bag, "--html", out)
    page = out.read_text()
    assert f"steady-state RMSE {printed:.4g} % of p-p" in page


def test_the_error_spectrum_of_a_series_mode_peaks_at_the_mode(tmp_path):
    from pea_stage.stages import load_stage

    bag, _ = write_fast_bag(tmp_path / "bag", stage="realistic_mode2_series")
    out = tmp_path / "report.html"
    metrics(bag, "--html", out)
    (spectrum,) = page_data(out.read_text())["spectra"]
    mode = load_stage("realistic_mode2_series").second_mode.frequency_hz
    assert any(hz == mode for _, hz in spectrum["modes_hz"])  # marked on the plot
    f, asd = np.array(spectrum["freq_hz"]), np.array(spectrum["asd_nm_rthz"])
    # the largest bin of 0.5–1.5 × the mode is the closed loop's resonance beside it (the
    # feedback moves it: 1670 Hz for the 1800 Hz mode, the sensitivity's dip at the mode)
    band = (f > 0.5 * mode) & (f < 1.5 * mode)
    peak = f[band][np.argmax(asd[band])]
    assert abs(peak - mode) <= 0.1 * mode, (peak, mode)
    around = band & (np.abs(f - mode) > 0.2 * mode)
    assert asd[band].max() > 4 * np.median(asd[around]), (asd[band].max(), np.median(asd[around]))
    assert spectrum["noise_floor_nm_rthz"] == pytest.approx(1.0 * np.sqrt(2 / 1e4))


@needs_browser
def test_the_html_report_renders_in_headless_chromium(fast_bag, tmp_path):
    out = tmp_path / "report.html"
    metrics(fast_bag, "--html", out)
    driver = browser(tmp_path)
    try:
        driver.get(out.as_uri())
        tables = driver.execute_script(
            "return Array.from(document.querySelectorAll('table'), t => t.tBodies[0].rows.length)")
        images = driver.execute_script(
            "return Array.from(document.images, i => [i.complete, i.naturalWidth, i.naturalHeight])")
        lines = driver.execute_script("return document.body.innerText").splitlines()
        shot = driver.get_screenshot_as_png()
    finally:
        driver.quit()
        shutil.rmtree(tmp_path / "profile", ignore_errors=True)
    assert len(tables) >= 2 and all(rows > 0 for rows in tables), tables
    assert len(images) >= 5, images
    assert all(done and width > 0 and height > 0 for done, width, height in images), images
    assert shot[:8] == b"\x89PNG\r\n\x1a\n" and len(shot) > 10_000
    first = "\n".join(lines[:14])  # the title and the table of what ran
    commit = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"],
                            capture_output=True, text=True).stdout.strip()
    for said in ("robust_ntsmc", "stage realistic", "10000 Hz", "backend sim", "complex",
                 f"commit {commit}", "realtime"):
        assert said in first, (said, first)
    assert "steady-state RMSE" in "\n".join(lines[:20])


@needs_browser
def test_two_runs_side_by_side(fast_bag, tmp_path):
    """`metrics A B --html`: a robust and a pid_ff run of the same experiment; every value
    of the page's table is the one `metrics --json` gives that run. With
    PEA_STAGE_WRITE_DOCS=1 its screenshot is written to docs/html_compare.png."""
    import os

    pid, _ = write_fast_bag(tmp_path / "pid_ff", law="pid_ff")
    out = tmp_path / "compare.html"
    metrics(fast_bag, pid, "--html", out)
    reports = [json.loads(metrics(bag, "--format", "json").stdout) for bag in (fast_bag, pid)]
    driver = browser(tmp_path)
    try:
        driver.set_window_size(1100, 1500)
        driver.get(out.as_uri())
        cells = driver.execute_script(
            "return Array.from(document.querySelectorAll('#metrics tbody tr'), r => "
            "Array.from(r.cells, c => [c.dataset.key || null, c.dataset.value || null, "
            "c.innerText]))")
        title = driver.execute_script("return document.querySelector('h1').innerText")
        if os.environ.get("PEA_STAGE_WRITE_DOCS") == "1":
            (ROOT / "docs" / "html_compare.png").write_bytes(driver.get_screenshot_as_png())
    finally:
        driver.quit()
        shutil.rmtree(tmp_path / "profile", ignore_errors=True)
    from pea_stage.analysis.html_report import _lookup

    assert "robust_ntsmc" in title and "compared" in title
    checked = 0
    for row in cells:
        label, a, b, ratio = row[0][2], row[1], row[2], row[3][2]
        for (key, value, text), report in zip((a, b), reports):
            if key is None:
                continue
            expected = _lookup(report, key)
            assert float(value) == pytest.approx(expected, rel=1e-12, abs=1e-300), (label, key)
            assert float(text) == pytest.approx(expected, rel=5e-4), (label, text, expected)
            checked += 1
        if a[0] and b[0] and _lookup(reports[0], a[0]):
            assert float(ratio.strip("× ")) == pytest.approx(
                _lookup(reports[1], b[0]) / _lookup(reports[0], a[0]), rel=5e-3), label
    assert checked >= 2 * 15, checked
    labels = [row[0][2] for row in cells]
    assert any(label.startswith("steady state (t ≥ 0.5 s): RMSE nm") for label in labels)
    assert any(label.startswith("whole run") for label in labels)


def test_a_lockstep_bag_with_velocity_gets_its_measured_phase_plane(tmp_path):
    from test_recording import write_run

    from pea_stage.analysis.report import report
    from pea_stage.recording.runs import load_run
    from pea_stage.tools.html_report import write_html_report

    write_run(tmp_path / "bag")  # measured_state with velocity, command, controller_state
    run = load_run(tmp_path / "bag")
    page = write_html_report(tmp_path / "report.html", run, report(run)).read_text()
    assert "step 10 µm at 0 s: rise s" in page and page.count("data:image/png;base64,") >= 5
    assert "phase plane (e1, e2)</figcaption>" in page  # e2 measured, not derived
    assert "every recorded parameter" not in page  # none recorded: no such table
    # no stage recorded: not the published model
    assert "beside the published" not in page and "<th>published</th>" not in page
