#!/usr/bin/env python3
"""The fault campaign: runs each fault case, measures it and writes the table of
docs/reliability.md (between its markers) and the figures as JSON beside it.

Per case: whether the applied voltage ever left its limits (from the plant's
measured_state, which carries the applied voltage, checked against the bag; from the
voltages the GCS emulator received; from what the fast loop wrote), the time from the
fault to the safe voltage, what the bag lost, and whether the run recovered without a
restart. Groups (scripts/fault_ros.py, fault_inputs.py, fault_hw.py; this file):

  rig        a real-time run of recorder, plant, controller, trajectory (1 kHz):
             SIGSTOP 50 ms / 2 s then SIGCONT of each node; floods of bad messages on
             command, measured_state, reference; parameter fuzzing (hypothesis, the
             SetParameters service); a second recorder on a small tmpfs that fills;
             then SIGKILL of trajectory, controller, recorder, plant
  gcs        plant on backend pi_gcs: late, garbled, truncated replies, a server that
             closes mid-reply
  stage      the fast-loop stage process: SIGSTOP 50 ms / 2 s, SIGKILL
  stagenode  the stage node on the fake DAQ (scripts/fault_stage.py), tracking streamed
             references, recorded: the reference publisher stalled and killed, a
             parameter flood, a CPU and a memory hog, the recorder on a full disk, DAQ
             late reads and a read error, SIGSTOP 2 s and SIGKILL with the DAQ's watchdog
             armed, a second stage node on the same device; each case checked: the
             voltage within limits, its expected safe state, the samples before the
             fault in the bag (a case that fails says FAILED, and the exit code is 1)
  daq        errors of the fake DAQmx library, late samples, a killed process
  recording  disk full (ENOSPC from a patched writer file, in-process), bags
             truncated at random offsets (package reader and rosbags)

Usage: scripts/fault_campaign.py [--cases REGEX] [--quick] [--out docs/reliability.md]
[--json PATH] (default: the --out path with .json). --quick: only the cheap cases
(daq, recording, stagenode). Prints one line per case. --keep-rows: the table's rows of
the cases not run are kept from the --out file (a subset regenerated, e.g. --cases
'^stage node' --keep-rows).
"""

from __future__ import annotations

import argparse
import errno
import json
import os
import random
import re
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from fault_ros import NS, ROOT, Rig, U_MAX, U_MIN, FLUSH_PERIOD_S  # noqa: E402

BEGIN, END = "<!-- fault-campaign:begin -->", "<!-- fault-campaign:end -->"
TMPFS_SIZE = "2m"


# -- recording faults, in-process --------------------------------------------------
def _joint_state_cdr():
    import numpy as np

    from pea_stage.recording.writer import TYPESTORE

    JointState = TYPESTORE.types["sensor_msgs/msg/JointState"]
    Header = TYPESTORE.types["std_msgs/msg/Header"]
    Time = TYPESTORE.types["builtin_interfaces/msg/Time"]
    message = JointState(header=Header(stamp=Time(sec=1, nanosec=0), frame_id=""),
                         name=["stage_x"], position=np.array([1e-6]),
                         velocity=np.array([0.0]), effort=np.array([3.7]))
    return bytes(TYPESTORE.serialize_cdr(message, "sensor_msgs/msg/JointState"))


class FullDisk:
    """A file object that fails with ENOSPC once ``limit`` bytes were written."""

    def __init__(self, handle, limit: int) -> None:
        self.handle, self.limit, self.written = handle, limit, 0

    def write(self, data) -> int:
        if self.written + len(data) > self.limit:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        self.written += len(data)
        return self.handle.write(data)

    def __getattr__(self, name):
        return getattr(self.handle, name)


def disk_full_enospc(out: Path, limit: int = 256 * 1024) -> dict:
    """The package's writer (flush period 0.1 s) writing a 2 kHz-like stream to a file
    that fails with ENOSPC after ``limit`` bytes: what write() raises, whether the bag
    opens, and the time span written before the failure that the bag lacks."""
    from pea_stage.recording import writer as writer_module
    from pea_stage.recording.reader import open_bag

    cdr, bag = _joint_state_cdr(), out / "enospc_bag"
    real_open = open
    writer_module.open = lambda *a, **k: FullDisk(real_open(*a, **k), limit)
    written, wall, raised, t_ns = [], [], "nothing", time.time_ns()
    try:
        writer = writer_module.BagWriter(bag, flush_period=0.1).open()
        connection = writer.add_connection(f"/{NS}/measured_state", "sensor_msgs/msg/JointState")
        try:
            for k in range(2_000_000):
                stamp = t_ns + k * 500_000
                writer.write(connection, stamp, cdr)
                written.append(stamp)
                wall.append(time.monotonic())
                if k % 200 == 0:
                    time.sleep(0.02)  # wall time for the flush period
        except OSError as error:
            raised = f"OSError {errno.errorcode.get(error.errno, error.errno)}"
        try:
            writer.close()
            closed = "close() ok"
        except Exception as error:  # noqa: BLE001
            closed = f"close() raised {type(error).__name__}"
    finally:
        del writer_module.open
    try:
        recovered = open_bag(bag)
        kept = recovered.log_times(f"/{NS}/measured_state")
        index = min(kept.size, len(written)) - 1  # the newest acknowledged write kept
        lost_ms = 1e3 * (wall[-1] - wall[index]) if index >= 0 else float("inf")
        lost = f"{max(0, len(written) - kept.size)} of {len(written)} acknowledged " \
               f"writes, the last {lost_ms:.0f} ms of wall time"
        opens = f"bag opens ({kept.size} messages, complete {recovered.complete})"
    except Exception as error:  # noqa: BLE001
        lost, lost_ms, opens = "all (unreadable)", float("inf"), f"bag unreadable: {error}"
    return {"case": "disk full (ENOSPC, patched writer file)", "voltage_ok": None,
            "t_safe_ms": None, "bag_lost": lost, "lost_ms": lost_ms,
            "recovered": "n/a (writer only)",
            "notes": f"write raised {raised}; {closed}; {opens}; flush period 0.1 s"}


def _rosbags_count(path: Path) -> str:
    try:
        from rosbags.highlevel import AnyReader

        with AnyReader([path]) as reader:
            return f"{sum(1 for _ in reader.messages())} messages"
    except Exception as error:  # noqa: BLE001
        return type(error).__name__


def _mcap_stream_count(path: Path) -> int:
    """Messages the mcap library's stream reader yields from a file before it fails
    (complete chunks only): what a cut file holds."""
    from mcap.records import Message
    from mcap.stream_reader import StreamReader

    count = 0
    with open(path, "rb") as handle:
        try:
            for record in StreamReader(handle).records:
                count += isinstance(record, Message)
        except Exception:  # noqa: BLE001 - the cut
            pass
    return count


def bag_truncation(out: Path, source: Path | None, cuts: int = 12, seed: int = 1) -> dict:
    """``cuts`` copies of a bag's .mcap cut at random offsets, each opened with the
    package's reader and with rosbags: how many open, and how many messages before
    the cut each kept (against the whole file's count)."""
    from pea_stage.recording.errors import BagError
    from pea_stage.recording.reader import open_bag
    from pea_stage.recording.writer import BagWriter

    if source is None or not source.exists():
        source, cdr = out / "truncation_source", _joint_state_cdr()
        with BagWriter(source, flush_period=1e9, chunk_size=16 * 1024) as writer:
            connection = writer.add_connection(f"/{NS}/measured_state", "sensor_msgs/msg/JointState")
            for k in range(5_000):
                writer.write(connection, 10**18 + k * 10**6, cdr)
    whole = open_bag(source).message_total
    mcap = next(source.glob("*.mcap"))
    size, rng = mcap.stat().st_size, random.Random(seed)
    opened, crashed, kept, rosbags = 0, [], [], {}
    for index in range(cuts):
        offset = rng.randrange(1, size)
        cut = out / f"cut_{index}"
        cut.mkdir()
        shutil.copy(source / "metadata.yaml", cut / "metadata.yaml")
        with open(mcap, "rb") as src, open(cut / mcap.name, "wb") as dst:
            dst.write(src.read(offset))
        try:
            bag = open_bag(cut)
            opened += 1
            kept.append(bag.message_total - _mcap_stream_count(cut / mcap.name))
        except BagError:
            pass
        except Exception as error:  # noqa: BLE001 - a crash of the reader: a finding
            crashed.append(f"{type(error).__name__} at {offset}")
        answer = _rosbags_count(cut)
        rosbags[answer if not answer.endswith("messages") else "reads"] = \
            rosbags.get(answer if not answer.endswith("messages") else "reads", 0) + 1
        shutil.rmtree(cut)
    kept_text = (f"{min(kept):+d} … {max(kept):+d} messages against mcap's stream reader "
                 f"on the same cut") if kept else "nothing"
    return {"case": "bag truncated at random offsets", "voltage_ok": None, "t_safe_ms": None,
            "bag_lost": f"kept {kept_text}", "recovered": "n/a (reading)",
            "crashes": crashed, "opened": opened, "cuts": cuts,
            "notes": f"package reader opens {opened}/{cuts} (BagError otherwise"
                     f"{', CRASH: ' + '; '.join(crashed) if crashed else ''}); rosbags: "
                     f"{rosbags}; source {whole} messages, {size} bytes"}


# -- the rig's cases -----------------------------------------------------------------
class TmpfsRecorder:
    """A second recorder writing to a tmpfs of TMPFS_SIZE (root's mount), watched."""

    def __init__(self, rig: Rig, out: Path) -> None:
        self.mount, self.full_at = out / "tmpfs", None
        self.mount.mkdir()
        done = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={TMPFS_SIZE}", "tmpfs",
                               str(self.mount)], capture_output=True, text=True)
        self.ok = done.returncode == 0
        if self.ok:
            threading.Thread(target=self._watch, daemon=True).start()
            rig.start_extra("recorder_tmpfs", "recorder", "-r", f"__ns:=/{NS}",
                            "-r", "__node:=recorder_tmpfs", "-p", f"output:={self.mount / 'bag'}",
                            "-p", "stop_on_done:=false")

    def _watch(self) -> None:  # the time the disk filled, to 20 ms
        while self.full_at is None:
            self.poll()
            time.sleep(0.02)

    def poll(self) -> None:
        if self.ok and self.full_at is None:
            try:
                stat = os.statvfs(self.mount)
            except OSError:
                return
            if stat.f_bavail * stat.f_frsize < 16 * 1024:
                self.full_at = time.time_ns()

    def result(self, rig: Rig) -> dict:
        from fault_ros import bag_stamps

        process = rig.nodes["recorder_tmpfs"]
        alive = process.poll() is None
        log = rig.logs["recorder_tmpfs"].read_text(errors="replace")
        said = next((line.strip() for line in log.splitlines()
                     if "No space" in line or "ENOSPC" in line or "Errno 28" in line), "")
        try:
            stamps = bag_stamps(self.mount / "bag")
            failed = re.search(r"\] \[(\d+\.\d+)\]", said)  # the ENOSPC line's time
            lost_ms = (float(failed.group(1)) * 1e9 - int(stamps[-1])) / 1e6 \
                if failed and stamps.size else None
            opens = f"opens, {stamps.size} measured_state"
        except Exception as error:  # noqa: BLE001
            opens, lost_ms = f"unreadable: {error}", None
        return {"case": "disk full (tmpfs 2 MB) while recording", "voltage_ok": None,
                "t_safe_ms": None, "lost_ms": lost_ms,
                "bag_lost": (f"the last {lost_ms:.0f} ms before the failed write (flush period "
                             f"{FLUSH_PERIOD_S:g} s)" if lost_ms is not None
                             else "unknown") + f"; {opens}",
                "recovered": "recorder alive" if alive else f"recorder exited {process.poll()}",
                "notes": (said.split("]: ", 1)[-1].replace(str(self.mount), "<tmpfs>")[:160]
                          or "no ENOSPC message in its log")
                         + ("" if self.full_at else "; the tmpfs never filled")}

    def close(self) -> None:
        if self.ok:
            subprocess.run(["umount", "-l", str(self.mount)], capture_output=True)


def _rig_steps(rig: Rig, quick: bool):
    """(case name, what runs it) in the rig's order: the faults the loop survives
    first, the kills last."""
    import fault_inputs

    steps = [("baseline (no fault, 5 s)", lambda: rig.baseline())]
    steps += [(f"{how} {node}", lambda node=node, how=how: rig.signal_case(node, how))
             for node in ("trajectory", "recorder", "controller", "plant")
             for how in ("stop50ms", "stop2s")]
    steps += [(f"flood {topic} {payload}",
               lambda topic=topic, payload=payload: fault_inputs.flood(rig, topic, payload))
              for topic in fault_inputs.TOPICS for payload in fault_inputs.PAYLOADS]
    steps += [(f"param fuzz {node}", lambda node=node: fault_inputs.fuzz_parameters(
        rig, node, 15 if quick else 40)) for node in ("controller", "plant")]
    steps += [("disk full (tmpfs 2 MB) while recording", None)]
    steps += [(f"kill {node}", lambda node=node: rig.signal_case(node, "kill"))
              for node in ("trajectory", "recorder", "controller", "plant")]
    return steps


def _attempt(name: str, step) -> dict:
    try:
        return _logged(step())
    except Exception as error:  # noqa: BLE001 - the table says so
        return _logged({"case": name, "voltage_ok": None, "recovered": "no",
                        "notes": f"ERROR {type(error).__name__}: {str(error)[:300]}"})


def rig_cases(out: Path, wanted, quick: bool) -> list[dict]:
    """The main real-time run (see the module's doc): one run, the faults in turn."""
    if not any(wanted(name) for name, _ in _rig_steps(None, quick)):
        return []  # no rig for a subset without its cases
    rig, results, tmpfs, killed_recorder = Rig(out), [], None, None
    try:
        rig.start()
        if wanted("disk full (tmpfs 2 MB) while recording"):
            tmpfs = TmpfsRecorder(rig, out)
        for name, step in _rig_steps(rig, quick):
            if not wanted(name):
                continue
            if step is None:  # the tmpfs recorder: wait for the disk to fill
                deadline = time.monotonic() + 30
                while tmpfs.full_at is None and time.monotonic() < deadline:
                    tmpfs.poll()
                    time.sleep(0.05)
                time.sleep(2 * FLUSH_PERIOD_S)
                step = lambda: tmpfs.result(rig)  # noqa: E731
            results.append(_attempt(name, step))
            crashed = rig.revive() if not name.startswith("kill") else ""
            if crashed:  # the case's finding; the campaign restarted the node
                results[-1]["crashed"] = crashed
                results[-1]["recovered"] = f"no: {crashed}; restarted by the campaign"
            if tmpfs is not None:
                tmpfs.poll()
            if name == "kill recorder":
                killed_recorder = results[-1]
            elif killed_recorder is not None:
                results[-1]["bag_lost"] = "n/a (recorder killed before)"
    finally:
        rig.close()
        if tmpfs is not None:
            tmpfs.close()
    rig.bag_losses([r for r in results if "window_ns" in r and r is not killed_recorder])
    if killed_recorder is not None and "window_ns" in killed_recorder:
        killed_recorder["bag_lost"] = _killed_recorder_loss(rig, killed_recorder)
    return results


def _killed_recorder_loss(rig: Rig, result: dict) -> str:
    """The listener's measurements before the kill that the killed bag lacks."""
    from fault_ros import bag_stamps
    from pea_stage.recording.reader import open_bag

    t_kill = result["window_ns"][0]
    try:
        bag = open_bag(rig.bag)
        kept = bag_stamps(rig.bag)
    except Exception as error:  # noqa: BLE001
        return f"bag unreadable: {error}"
    newest = int(kept[kept <= t_kill].max()) if kept.size else 0
    result["lost_ms"] = (t_kill - newest) / 1e6
    return (f"the last {result['lost_ms']:.0f} ms before the kill (flush period "
            f"{FLUSH_PERIOD_S:g} s); bag opens, complete {bag.complete}")


def _logged(result: dict) -> dict:
    print(f"{result['case']}: voltage within limits {result.get('voltage_ok')}, "
          f"safe after {result.get('t_safe_ms')} ms, recovered {result.get('recovered')}; "
          f"{result.get('notes', '')}", flush=True)
    return result


# -- the campaign ----------------------------------------------------------------------
def _hw(name):
    import fault_hw

    return getattr(fault_hw, name)


GROUPS = {
    "rig": lambda out, wanted, quick: rig_cases(out, wanted, quick),
    "gcs": lambda out, wanted, quick: _hw("gcs_cases")(out, wanted),
    "stage": lambda out, wanted, quick: _hw("stage_cases")(out, wanted),
    "stagenode": lambda out, wanted, quick: [
        _logged(r) for r in _stage_node("stage_node_cases")(out, wanted, quick)],
    "daq": lambda out, wanted, quick: _hw("daq_cases")(out, wanted),
    "recording": lambda out, wanted, quick: [
        r for name, make in (
            ("disk full (ENOSPC, patched writer file)", lambda: disk_full_enospc(out)),
            ("bag truncated at random offsets", lambda: bag_truncation(
                out, None if quick else out.parent / "rig" / "bag", cuts=8 if quick else 16)))
        if wanted(name) for r in [_logged(make())]],
}
QUICK = ("daq", "recording", "stagenode")


def _stage_node(name):
    import fault_stage

    return getattr(fault_stage, name)


def run(pattern: str, quick: bool, work: Path) -> list[dict]:
    def wanted(name: str) -> bool:
        return re.search(pattern, name) is not None

    results = []
    for group, cases in GROUPS.items():
        if quick and group not in QUICK:
            continue
        (work / group).mkdir(exist_ok=True)
        begin = time.monotonic()
        try:
            found = cases(work / group, wanted, quick)
        except Exception as error:  # noqa: BLE001 - the table says so
            found = [_logged({"case": f"{group} (group failed)", "voltage_ok": None,
                              "recovered": "no", "notes": f"ERROR {type(error).__name__}: "
                                                          f"{str(error)[:300]}"})]
        for result in found:
            result["group"] = group
        if found:
            print(f"-- {group}: {len(found)} cases in {time.monotonic() - begin:.0f} s", flush=True)
        results += found
    return results


def _cell(value) -> str:
    return "—" if value is None else str(value).replace("|", "/").replace("\n", " ")


def table(results: list[dict]) -> str:
    lines = ["| case | voltage within limits | applied voltage (V) | time to safe voltage (ms) "
             "| lost from the bag | recovered without restart | notes |",
             "|---|---|---|---|---|---|---|"]
    for r in results:
        ok = {True: "yes", False: "**NO**", None: "n/a"}[r.get("voltage_ok")]
        span = f"{r['u_lo']:.3f} … {r['u_hi']:.3f}" if r.get("u_lo") is not None else None
        t_safe = f"{r['t_safe_ms']:.0f}" if r.get("t_safe_ms") is not None else None
        lines.append("| " + " | ".join(_cell(v) for v in (
            r["case"], ok, span, t_safe, r.get("bag_lost"), r.get("recovered"),
            r.get("notes"))) + " |")
    return "\n".join(lines)


HEADER = """# Reliability: the fault campaign

Generated by `scripts/fault_campaign.py` (the table between the markers and
docs/reliability.json; the text outside them is kept). Limits: [{lo:g}, {hi:g}] V on the
1 kHz rig (plant backend sim, watchdog 20 periods, slew 250 V/s, safe voltage 0 V),
[-4, 20] V on the GCS path, the law's limits in the fast loop. "Time to safe voltage":
from the fault to the first applied sample at the safe voltage ("—": never went there,
e.g. the loop held or resumed). "Lost from the bag": measurements the campaign's
listener received that the bag lacks, in the case's window.

"""


def _row_case(line: str) -> str:
    return line.strip().strip("|").split("|")[0].strip()


def kept_rows(results: list[dict], out: Path, json_path: Path):
    """The table of ``results`` merged into the rows of the run in ``out`` (and its
    JSON): each old row kept as it is unless its case ran now, the new rows in their
    group's place (GROUPS order); returns (table, cases for the JSON, the old run's
    line)."""
    text = out.read_text()
    inner = text[text.index(BEGIN) + len(BEGIN):text.index(END)]
    lines = inner.strip().splitlines()
    old_run = next((line for line in lines if line.startswith("Run ")), "")
    old_rows = [line for line in lines if line.startswith("| ") and
                _row_case(line) not in ("case",) and not line.startswith("|---")]
    old_cases = json.loads(json_path.read_text())["cases"] if json_path.exists() else []
    group_of = {c["case"]: c.get("group") for c in old_cases}
    new_rows = {r["case"]: line for r, line in
                zip(results, table(results).splitlines()[2:])}
    new_group = {r["case"]: r.get("group") for r in results}
    rows, cases, done = [], [], set()
    by_case = {c["case"]: c for c in old_cases}
    for group in GROUPS:
        for line in old_rows:
            case = _row_case(line)
            if group_of.get(case) != group or case in new_rows:
                continue
            rows.append(line)
            if case in by_case:
                cases.append(by_case[case])
        for r in results:
            if new_group[r["case"]] == group and r["case"] not in done:
                rows.append(new_rows[r["case"]])
                cases.append(r)
                done.add(r["case"])
    head = table([]).splitlines()
    return "\n".join(head + rows), cases, old_run


def write_outputs(results: list[dict], out: Path, json_path: Path, meta: dict,
                  keep_rows: bool = False) -> None:
    run_line = (f"Run {meta['finished']} in {meta['wall_s']:.0f} s; load average "
                f"{meta['load_before']} before, {meta['load_after']} after (a shared 2-core "
                f"machine); cases `{meta['cases']}`{' (--quick)' if meta['quick'] else ''}.")
    rendered, cases = table(results), results
    if keep_rows and out.exists() and BEGIN in out.read_text():
        rendered, cases, old_run = kept_rows(results, out, json_path)
        run_line += (" The other rows are kept as they were, from the earlier run: "
                     + old_run.removeprefix("Run "))
        meta = meta | {"kept_rows_from": old_run}
    body = f"{BEGIN}\n\n{run_line}\n\n{rendered}\n\n{END}"
    text = out.read_text() if out.exists() else HEADER.format(lo=U_MIN, hi=U_MAX)
    if BEGIN in text and END in text:
        text = text[:text.index(BEGIN)] + body + text[text.index(END) + len(END):]
    else:
        text = text.rstrip() + "\n\n" + body + "\n"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    json_path.write_text(json.dumps({"meta": meta, "cases": cases}, indent=1,
                                    default=str) + "\n")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cases", default=".", help="regex on the case names (default: all)")
    parser.add_argument("--quick", action="store_true", help="only the cheap groups (daq, recording)")
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "reliability.md")
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument("--keep", type=Path, default=None, help="work directory to keep")
    parser.add_argument("--keep-rows", action="store_true",
                        help="keep the --out table's rows of the cases not run now")
    args = parser.parse_args(argv)
    load_before = " ".join(f"{v:.2f}" for v in os.getloadavg())
    begin = time.monotonic()
    work = args.keep or Path(tempfile.mkdtemp(prefix="fault_campaign_"))
    work.mkdir(parents=True, exist_ok=True)
    try:
        results = run(args.cases, args.quick, work)
    finally:
        if args.keep is None:
            shutil.rmtree(work, ignore_errors=True)
    meta = {"finished": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
            "wall_s": time.monotonic() - begin, "load_before": load_before,
            "load_after": " ".join(f"{v:.2f}" for v in os.getloadavg()),
            "cases": args.cases, "quick": args.quick, "cpus": os.cpu_count()}
    write_outputs(results, args.out, args.json or args.out.with_suffix(".json"), meta,
                  keep_rows=args.keep_rows)
    bad = [r["case"] for r in results if r.get("voltage_ok") is False]
    failed = [r["case"] for r in results if r.get("passed") is False]
    print(f"{len(results)} cases, voltage out of limits in {len(bad)}: {bad}; checks failed "
          f"in {len(failed)}: {failed}; table: {args.out}")
    return 1 if bad or failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
