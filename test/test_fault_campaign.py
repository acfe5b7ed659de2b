"""scripts/fault_campaign.py --quick on four cheap cases: a DAQ write error and late
DAQ samples (the fast loop on the fake DAQmx library), a bag truncated at random
offsets, and the stage node killed with the fake DAQ's watchdog armed (its AO at the
safe voltage, the samples before the kill in the recorder's bag). The generated table
has their rows, the voltage within limits for the DAQ ones (the run that ends on the
error ends at the safe voltage, in the period of the error), the stage node's checks
passed, and the JSON's figures agree with the table."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from fake_daq import build_library  # noqa: E402

pytestmark = pytest.mark.wall_clock  # never beside another wall-clock test (conftest.py)

ROOT = Path(__file__).resolve().parents[1]


def rows(markdown: str) -> dict[str, list[str]]:
    """The table's rows by case name: the cells after the name."""
    found = {}
    for line in markdown.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if line.startswith("| ") and len(cells) == 7 and cells[0] not in ("case", "---"):
            found[cells[0]] = cells[1:]
    return found


def test_the_quick_campaign_writes_the_rows_with_the_voltage_within_limits(tmp_path):
    # the fake DAQmx library first: no C compiler (cc, gcc, clang, or requirements.txt's
    # ziglang) is a failure here, not a skip, and the campaign's DAQ rows would say
    # "skipped" (fake_daq.FakeDaqBuildError says what to install)
    build_library()
    out = tmp_path / "reliability.md"
    (tmp_path / "reliability.md").write_text("# kept text\n\nabove the table\n")
    done = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "fault_campaign.py"), "--quick",
         "--cases", "daq write error|daq late samples|bag truncated|stage node: SIGKILL",
         "--out", str(out)],
        cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    text = out.read_text()
    assert text.startswith("# kept text\n\nabove the table\n")  # outside the markers: kept
    assert "<!-- fault-campaign:begin -->" in text and "load average" in text
    table = rows(text)
    kill = "stage node: SIGKILL (DAQ watchdog armed)"
    assert set(table) == {"daq write error", "daq late samples",
                          "bag truncated at random offsets", kill}, table
    for case in ("daq write error", "daq late samples"):
        assert table[case][0] == "yes", table[case]
    assert table["daq write error"][2] == "0"  # safe voltage in the error's period
    assert table["daq write error"][4].startswith("no: the run ends at the safe voltage")
    assert table["daq late samples"][4] == "yes"
    assert "package reader opens" in table["bag truncated at random offsets"][5]

    figures = {c["case"]: c for c in json.loads(out.with_suffix(".json").read_text())["cases"]}
    write = figures["daq write error"]
    assert write["voltage_ok"] is True and write["limits"] == [-4.0, 20.0]
    assert -4.0 <= write["u_lo"] <= write["u_hi"] <= 20.0
    truncated = figures["bag truncated at random offsets"]
    assert truncated["crashes"] == [] and truncated["opened"] == truncated["cuts"]
    # the stage node's row: checked by the campaign (voltage, the AO at the safe voltage
    # by the watchdog, every sample before the kill in the bag), not only printed
    assert table[kill][0] == "yes" and table[kill][3].startswith("0 of "), table[kill]
    assert not table[kill][5].startswith("**FAILED**"), table[kill]
    killed = figures[kill]
    assert killed["passed"] and killed["state_ok"] and killed["bag_ok"], killed
    # the AO safe within 3 watchdog timeouts + 100 ms (the fake's watchdog, an ordinary
    # process, polls every 5 ms: 17-88 ms here at load 8-12); 1 s of samples bagged
    assert killed["t_safe_ms"] <= 3 * 20.0 + 100.0, killed
    assert int(table[kill][3].split()[2]) >= 10_000, table[kill]
