"""Event markers: LSL in a real Xvfb session, serial through a pseudo-terminal, parallel.

The LSL test opens a real inlet (pylsl, liblsl) in this process on the outlet of a session
running in a child process. Serial and parallel ports cannot be real here: the serial
path writes through PsychoPy's ``SerialDevice`` (pyserial) to a pseudo-terminal
(``os.openpty``) read back on its other end; the parallel path goes through PsychoPy's
``parallel.ParallelPort`` (pyparallel's ppdev driver) with only the kernel call,
``fcntl.ioctl``, replaced by a recorder.
"""

from __future__ import annotations

import json
import os
import struct
import subprocess
import time
from pathlib import Path

import pytest
from experiments_support import ROOT, SYNERGY, read_tsv
from lab_support import lab_design, session_files
from xvfb_display import xvfb_display  # noqa: F401

from experiments import design as edesign
from experiments.triggers import EVENT_COLUMNS, MarkerSender, check_triggers
from synergy_core.cli import main


@pytest.mark.parametrize(
    "table,key",
    [
        ('backend = "usb"', "[triggers.backend] 'usb': use one of none, lsl, parallel, serial"),
        ("codes = { onset = 300 }", "[triggers.codes.onset]"),
        ("codes = { start = 3 }", "[triggers.codes.start] unknown event"),
        ("pulse_ms = 0", "[triggers.pulse_ms]"),
        ('backend = "serial"', "[triggers.port] the serial backend needs a port"),
        ("rate = 3", "[triggers.rate] unknown key"),
    ],
)  # fmt: skip
def test_bad_triggers_table_is_refused_with_one_line(tmp_path, capsys, table, key):
    path = lab_design(tmp_path, f"[triggers]\n{table}\n")
    with pytest.raises(edesign.DesignError) as err:
        edesign.load(path)
    assert str(path) in str(err.value) and key in str(err.value)
    assert main(["experiment", "check", str(path)]) == 2
    err_lines = capsys.readouterr().err.strip().splitlines()
    assert len(err_lines) == 1 and key in err_lines[0]


def test_lsl_inlet_receives_every_marker_at_the_flip(tmp_path, xvfb_display):  # noqa: F811
    """A real session (Xvfb, xdotool key presses): the inlet gets every marker of the
    events file, with the LSL timestamps that map the frames file's flips within 1 ms."""
    import pylsl

    name = f"synergy-test-{os.getpid()}"
    design = lab_design(tmp_path, f'[triggers]\nbackend = "lsl"\nstream_name = "{name}"\n'
                        "wait_for_consumer_s = 120\n", repeats=2)  # fmt: skip
    out = tmp_path / "data"
    proc = subprocess.Popen([*SYNERGY, "experiment", "run", str(design), "--participant", "1",
                             "--out", str(out), "--simulate", "5", "--simulate-input", "xdotool",
                             "--window", "400x300"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)  # fmt: skip
    try:
        streams = pylsl.resolve_byprop("name", name, 1, 120.0)
        assert streams, "the session's LSL outlet was not found"
        inlet = pylsl.StreamInlet(streams[0], recover=False)
        inlet.open_stream(60.0)
        received = []
        while True:
            try:
                sample, ts = inlet.pull_sample(timeout=0.2)
            except pylsl.util.LostError:  # the session closed its outlet
                break
            if sample is not None:
                received.append((sample[0], ts))
            elif proc.poll() is not None:
                break
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, stderr[-3000:]
    f = session_files(out, "1")
    events, frames, trials = read_tsv(f["events"]), read_tsv(f["frames"]), read_tsv(f["beh"])
    assert list(events[0]) == list(EVENT_COLUMNS)
    kinds = [e["trial_type"] for e in events]
    assert kinds.count("stimulus_onset") == kinds.count("stimulus_offset") == len(trials) == 4
    assert kinds.count("response") == 4 and kinds.count("block_start") == 1
    # every marker of the events file arrived, in order, with the recorded code and time
    assert [c for c, _ in received] == [int(e["value"]) for e in events]
    for (_, ts), e in zip(received, events, strict=True):
        assert ts == pytest.approx(float(e["lsl_time_s"]), abs=1e-6)
    meta = json.loads(f["json"].read_text())["Display"]
    zero = meta["Triggers"]["lsl_clock_at_session_start_s"]
    assert meta["Triggers"]["stream_name"] == name
    assert meta["monitor"]["name"] == "testlab" and meta["monitor"]["resolution"] == [1920, 1080]
    # flip markers: at a flip of the frames file, on the LSL clock within 1 ms
    flips = {(fr["trial"], fr["flip_s"]) for fr in frames}
    for (_, ts), e in zip(received, events, strict=True):
        if e["trial_type"] == "response":
            continue
        assert (e["trial"], e["onset"]) in flips
        assert abs(ts - (zero + float(e["onset"]))) < 1e-3
    for r in trials:  # onset / offset markers are the trial's onset_s / offset_s flips
        mine = {e["trial_type"]: float(e["onset"]) for e in events if e["trial"] == r["trial"]}
        assert mine["stimulus_onset"] == pytest.approx(float(r["onset_s"]), abs=1e-6)
        assert mine["stimulus_offset"] == pytest.approx(float(r["offset_s"]), abs=1e-6)
        rt = mine["response"] - mine["stimulus_onset"]  # the key-down time
        assert rt == pytest.approx(float(r["rt_s"]), abs=1e-5)
    side = json.loads(f["events_json"].read_text())
    assert set(EVENT_COLUMNS) <= set(side) and side["Triggers"]["backend"] == "lsl"
    _validator_accepts(out, [f["events"], f["events_json"]])


def _validator_accepts(root, files) -> None:
    """The official BIDS validator reports nothing about ``files`` (valid BIDS names
    and contents); the dataset description is the ``bids`` layout's, written here if the
    session did not."""
    validator = ROOT / ".tools" / "bids" / "node_modules" / ".bin" / "bids-validator"
    assert validator.exists(), "run `bash bootstrap.sh test` (installs the validator)"
    desc = root / "dataset_description.json"
    if not desc.exists():
        desc.write_text('{"Name": "lab markers", "BIDSVersion": "1.9.0"}')
    run = subprocess.run([str(validator), str(root), "--json"], capture_output=True,
                         text=True, timeout=300)  # fmt: skip
    report = json.loads(run.stdout)
    named = {Path(x["file"]["relativePath"]).name for kind in ("errors", "warnings")
             for issue in report["issues"][kind] for x in issue["files"]
             if x.get("file")}  # fmt: skip
    assert named.isdisjoint({Path(p).name for p in files}), named


def _spec(tmp_path, table: str) -> dict:
    return check_triggers(tmp_path / "d.toml", {**table})


def test_serial_trigger_pulses_through_a_pseudo_terminal(tmp_path):
    """PsychoPy's SerialDevice writes the code, then 0 after the pulse width."""
    import termios
    import tty

    from psychopy import core

    master, slave = os.openpty()
    tty.setraw(master)
    tty.setraw(slave)
    termios.tcflush(master, termios.TCIOFLUSH)
    port = os.ttyname(slave)
    spec = _spec(tmp_path, {"backend": "serial", "port": port, "pulse_ms": 30,
                            "codes": {"onset": 17, "response": 99}})  # fmt: skip
    sender = MarkerSender(spec, core.getTime)
    try:
        got = []

        def read_until(n: int, timeout: float = 5.0) -> None:
            end = time.monotonic() + timeout
            while len(got) < n and time.monotonic() < end:
                import select

                ready, _, _ = select.select([master], [], [], 0.05)
                if ready:
                    got.extend((b, time.monotonic()) for b in os.read(master, 64))

        sender.queue("onset", 3, "main")
        sender.fire()
        read_until(2)
        sender.send_at("response", 3, "main", core.getTime(), 0.0)
        read_until(4)
    finally:
        sender.close()
        os.close(master)
        os.close(slave)
    assert [b for b, _ in got] == [17, 0, 99, 0]
    width = got[1][1] - got[0][1]
    assert 0.025 <= width <= 0.5  # held for the pulse width (30 ms), reset after it
    markers = sender.take()
    assert [(m.kind, m.code, m.trial) for m in markers] == [("onset", 17, 3), ("response", 99, 3)]
    assert all(m.duration_s == pytest.approx(0.03) for m in markers)


def test_parallel_trigger_through_psychopy_parallelport(tmp_path, monkeypatch):
    """PsychoPy's ParallelPort (pyparallel, ppdev): the data lines get the code, then 0.

    Only the kernel call is replaced: ``fcntl.ioctl`` on the device node records the ppdev
    requests (the node is a plain file here).
    """
    import fcntl

    import parallel.parallelppdev as ppdev
    from psychopy import core

    calls = []

    def ioctl(fd, request, arg=0, *rest):
        calls.append((request, arg, time.monotonic()))
        return arg

    node = tmp_path / "parport0"
    node.write_bytes(b"")
    monkeypatch.setattr(fcntl, "ioctl", ioctl)
    spec = _spec(tmp_path, {"backend": "parallel", "address": str(node), "pulse_ms": 20,
                            "codes": {"block": 200, "offset": 5}})  # fmt: skip
    sender = MarkerSender(spec, core.getTime)
    try:
        sender.queue("block", 1, "main")
        sender.fire()
        time.sleep(0.2)
        sender.queue("offset", 1, "main")
        sender.fire()
        time.sleep(0.2)
    finally:
        sender.close()
    data = [(struct.unpack("B", a)[0], t) for r, a, t in calls if r == ppdev.PPWDATA]
    assert [d for d, _ in data] == [0, 200, 0, 5, 0]  # 0: the driver's reset on opening
    assert 0.015 <= data[2][1] - data[1][1] <= 0.15
    assert any(r == ppdev.PPCLAIM for r, _, _ in calls)


def test_unopenable_parallel_port_is_one_line(tmp_path):
    from psychopy import core

    from experiments.triggers import TriggerError

    spec = _spec(tmp_path, {"backend": "parallel", "address": str(tmp_path / "none")})
    with pytest.raises(TriggerError, match=r"\[triggers\] address .*cannot open the parallel"):
        MarkerSender(spec, core.getTime)


def test_resumed_events_file_keeps_only_committed_trials(tmp_path):
    """A killed session's markers of its unfinished trial (and a cut line) are dropped."""
    from experiments.triggers import EventsFile, Marker

    ev = EventsFile(tmp_path, "sub-1_ses-1_task-t")
    ev.write([Marker("block", 4, 1, "main", 10.0, 0.5), Marker("onset", 1, 1, "main", 10.2, 0.7)])
    ev.write([Marker("onset", 1, 2, "main", 12.0, 2.5)])
    ev.close()
    with open(ev.path, "a") as f:
        f.write("3.0\t0.000000\tstimulus_off")  # killed mid-line
    again = EventsFile(tmp_path, "sub-1_ses-1_task-t", done={"1"})
    again.write([Marker("onset", 1, 2, "main", 20.0, 1.0)])
    again.close()
    rows = read_tsv(again.path)
    assert [(r["trial"], r["trial_type"]) for r in rows] == [
        ("1", "block_start"), ("1", "stimulus_onset"), ("2", "stimulus_onset")]  # fmt: skip
    assert rows[-1]["lsl_time_s"] == "20.000000"


def test_sigkill_then_resume_gives_each_trial_its_markers_once(tmp_path, xvfb_display):  # noqa: F811
    import signal

    design = lab_design(tmp_path, '[triggers]\nbackend = "lsl"\nstream_name = "kill-test"\n',
                        repeats=3)  # fmt: skip
    out = tmp_path / "data"
    args = [*SYNERGY, "experiment", "run", str(design), "--participant", "1", "--out", str(out),
            "--simulate", "5", "--simulate-input", "xdotool", "--window", "400x300"]
    f = session_files(out, "1")
    proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 180
    while time.monotonic() < deadline and (not f["beh"].exists() or len(read_tsv(f["beh"])) < 2):
        time.sleep(0.02)
    time.sleep(0.3)  # into the next trial: its markers are sent, not committed
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert 2 <= len(read_tsv(f["beh"])) < 6
    resumed = subprocess.run([*args, "--resume"], capture_output=True, text=True, timeout=300)
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    trials, events = read_tsv(f["beh"]), read_tsv(f["events"])
    assert [r["trial"] for r in trials] == [str(i) for i in range(1, 7)]
    for r in trials:
        mine = [e["trial_type"] for e in events if e["trial"] == r["trial"]]
        assert sorted(set(mine) - {"block_start"}) == ["response", "stimulus_offset",
                                                        "stimulus_onset"]  # fmt: skip
        assert len(mine) == len(set(mine))  # once each
    # the block starts again where the resumed run started
    starts = [e["trial"] for e in events if e["trial_type"] == "block_start"]
    assert starts[0] == "1" and len(starts) == 2
    lsl = [float(e["lsl_time_s"]) for e in events]
    assert lsl == sorted(lsl)  # one clock across both runs


def test_missing_port_stops_before_the_window(tmp_path, capsys):
    for table, key in (('backend = "parallel"\naddress = "/dev/parport-none"', "address"),
                       ('backend = "serial"\nport = "/dev/ttyUSB-none"', "port")):  # fmt: skip
        design = lab_design(tmp_path, f"[triggers]\n{table}\n")
        out = tmp_path / "data"
        code = main(["experiment", "run", str(design), "--participant", "1", "--out", str(out),
                     "--simulate", "1"])  # fmt: skip
        lines = capsys.readouterr().err.strip().splitlines()
        assert code == 2 and len(lines) == 1 and f"[triggers] {key} '/dev/" in lines[0]
        assert "no such device" in lines[0] and not out.exists()
