"""Event markers for EEG/MEG/eye trackers: LSL, parallel and serial ports, the events file.

A design's ``[triggers]`` table::

    [triggers]
    backend = "lsl"            # lsl | parallel | serial | none (events file only)
    address = "/dev/parport0"  # parallel: device node (Linux) or port address (0x378)
    port = "/dev/ttyUSB0"      # serial: the port; baudrate = 115200
    codes = { block = 4, onset = 1, offset = 2, response = 3 }   # 1..255
    pulse_ms = 10              # parallel/serial: the code is held, then reset to 0
    stream_name = "synergy-markers"   # lsl: the outlet's name (type "Markers")
    wait_for_consumer_s = 0    # lsl: > 0: wait for a recorder's inlet before trial 1

Markers (block start, stimulus onset and offset, response) are sent at the flip that
shows them: the presenter queues them and :meth:`MarkerSender.fire` runs from
``win.callOnFlip``, right after the buffer swap. Each marker is time-stamped on the
LSL clock (``pylsl.local_clock``) at that moment and pushed with that timestamp; its
onset on the session clock is the flip time of the frames file. A response marker
carries the key-down time (sent when the key is seen). The offset between the session
clock (``psychopy.core.getTime``) and the LSL clock is measured at the start
(:func:`clock_offset`) and recorded, so every row of the frames file maps onto the LSL
clock of an EEG recording. :class:`EventsFile` appends the markers of each trial to the
BIDS ``*_events.tsv`` (with ``*_events.json``) in the session's ``beh`` folder before
the trial row is committed.
"""

from __future__ import annotations

import json
import os
import threading
from dataclasses import dataclass
from pathlib import Path

from synergy_core import SynergyError
from synergy_core.atomic import atomic_path
from synergy_core.config import RangeError, check

KEYS = {"backend", "address", "port", "baudrate", "codes", "pulse_ms", "stream_name",
        "wait_for_consumer_s"}  # fmt: skip
BACKENDS = ("none", "lsl", "parallel", "serial")
#: Marker kind -> default code.
CODES = {"onset": 1, "offset": 2, "response": 3, "block": 4}
#: Marker kind -> ``trial_type`` of the events file.
TRIAL_TYPES = {"block": "block_start", "onset": "stimulus_onset", "offset": "stimulus_offset",
               "response": "response"}  # fmt: skip
#: Seconds an LSL outlet with a recorder stays open after the last marker.
LINGER_S = 0.5
EVENT_COLUMNS = ("onset", "duration", "trial_type", "value", "trial", "block", "lsl_time_s")


class TriggerError(SynergyError, RuntimeError):
    """A trigger device cannot be opened or written (the message names it)."""


def _number(path, key, value, lo, hi, lo_open=False, integer=False):
    from experiments.design import fail

    if isinstance(value, bool) or not isinstance(value, int | float):
        fail(path, key, f"must be a number, got {value!r}")
    try:
        return check(value, "", lo, hi, lo_open=lo_open, integer=integer)
    except RangeError as err:
        fail(path, key, str(err).strip())


def check_triggers(path: Path, raw: dict | None) -> dict:
    """The validated ``[triggers]`` table, defaults filled in ({} when absent).

    Raises
    ------
    experiments.design.DesignError
        Naming the file and the key.
    """
    from experiments.design import fail

    if raw is None:
        return {}
    t = dict(raw)
    backend = t.get("backend", "none")
    if backend not in BACKENDS:
        fail(path, "triggers.backend", f"{backend!r}: use one of {', '.join(BACKENDS)}")
    out = {"backend": backend}
    codes = t.get("codes", {})
    if not isinstance(codes, dict):
        fail(path, "triggers.codes", "must be a table such as { onset = 1, offset = 2 }")
    for kind in codes:
        if kind not in CODES:
            fail(path, f"triggers.codes.{kind}", f"unknown event; events are {', '.join(CODES)}")
    out["codes"] = {k: int(_number(path, f"triggers.codes.{k}", codes.get(k, v), 1, 255,
                                   integer=True)) for k, v in CODES.items()}  # fmt: skip
    out["pulse_ms"] = _number(path, "triggers.pulse_ms", t.get("pulse_ms", 10), 0.0, 1000.0,
                              lo_open=True)  # fmt: skip
    out["wait_for_consumer_s"] = _number(path, "triggers.wait_for_consumer_s",
                                         t.get("wait_for_consumer_s", 0), 0.0, 3600.0)
    name = t.get("stream_name", "synergy-markers")
    if not isinstance(name, str) or not name:
        fail(path, "triggers.stream_name", f"must be a non-empty string, got {name!r}")
    out["stream_name"] = name
    address = t.get("address", "/dev/parport0")
    if not isinstance(address, str | int) or isinstance(address, bool) or address == "":
        fail(path, "triggers.address", f"a device node or a port number, got {address!r}")
    out["address"] = address
    port = t.get("port", "")
    if not isinstance(port, str):
        fail(path, "triggers.port", f"must be a serial port name, got {port!r}")
    if backend == "serial" and not port:
        fail(path, "triggers.port", "the serial backend needs a port (e.g. /dev/ttyUSB0)")
    out["port"] = port
    out["baudrate"] = int(_number(path, "triggers.baudrate", t.get("baudrate", 115200), 50,
                                  4_000_000, integer=True))  # fmt: skip
    return out


def clock_offset(clock, n: int = 50) -> float:
    """``pylsl.local_clock() - clock()``, from the tightest of ``n`` bracketed readings."""
    from pylsl import local_clock

    best = None
    for _ in range(n):
        a = clock()
        lsl = local_clock()
        b = clock()
        if best is None or b - a < best[0]:
            best = (b - a, lsl - (a + b) / 2.0)
    return best[1]


@dataclass
class Marker:
    """One marker sent: kind, code, trial and block, LSL time, session-clock onset."""

    kind: str
    code: int
    trial: int
    block: str
    lsl_time_s: float
    onset_s: float | None = None
    duration_s: float = 0.0

    def row(self) -> list:
        return [self.onset_s, self.duration_s, TRIAL_TYPES[self.kind], self.code, self.trial,
                self.block, self.lsl_time_s]  # fmt: skip


class _Port:
    """A code held on a parallel or serial port for the pulse width, then reset to 0."""

    def __init__(self, write, pulse_s: float):
        self.write, self.pulse_s = write, pulse_s
        self.lock = threading.Lock()
        self.timer: threading.Timer | None = None

    def pulse(self, code: int) -> None:
        with self.lock:
            if self.timer is not None:
                self.timer.cancel()
            self.write(code)
            self.timer = threading.Timer(self.pulse_s, self._reset)
            self.timer.daemon = True
            self.timer.start()

    def _reset(self) -> None:
        with self.lock:
            self.write(0)
            self.timer = None

    def close(self) -> None:
        with self.lock:
            if self.timer is not None:
                self.timer.cancel()
                self.write(0)


def _parallel(spec: dict):
    from psychopy import parallel

    address = spec["address"]
    try:
        port = parallel.ParallelPort(address=address)
    except Exception as err:  # driver errors: OSError, pyparallel's Exception
        raise TriggerError(f"[triggers] address {address!r}: cannot open the parallel port "
                           f"({err})") from None  # fmt: skip
    return port.setData, port


def _serial(spec: dict):
    """PsychoPy's ``SerialDevice`` (pyserial) on the port; a trigger box sends no reply.

    ``SerialDevice`` counts a port as opened only once the device answered its
    ``isAwake`` probe (with ``checkAwake=False`` it refuses every port): a write-only
    trigger input is awake as soon as the port is open.
    """
    from psychopy.hardware.serialdevice import SerialDevice

    class TriggerPort(SerialDevice):
        name = "serial trigger port"

        def isAwake(self) -> bool:
            return bool(self.com is not None and self.com.is_open)

    try:
        dev = TriggerPort(port=spec["port"], baudrate=spec["baudrate"], eol=b"",
                          pauseDuration=0.0)  # fmt: skip
    except Exception as err:  # DeviceNotConnectedError, SerialException
        raise TriggerError(f"[triggers] port {spec['port']!r}: cannot open the serial port "
                           f"({err})") from None  # fmt: skip

    def write(code: int) -> None:
        dev.sendMessage(int(code), autoLog=False)

    return write, dev


class MarkerSender:
    """Sends the design's markers through its backend and keeps them for the events file.

    Parameters
    ----------
    spec : dict
        The validated ``[triggers]`` table.
    clock : callable
        The session clock (``psychopy.core.getTime``).
    """

    def __init__(self, spec: dict, clock):
        self.spec, self.clock = spec, clock
        self.codes = spec["codes"]
        self.backend = spec["backend"]
        self.outlet = self.port = self.device = None
        self.pulse_s = spec["pulse_ms"] / 1e3 if self.backend in ("parallel", "serial") else 0.0
        if self.backend == "lsl":
            from pylsl import IRREGULAR_RATE, StreamInfo, StreamOutlet, cf_int32

            info = StreamInfo(spec["stream_name"], "Markers", 1, IRREGULAR_RATE, cf_int32,
                              f"synergy-lab-{os.getpid()}")  # fmt: skip
            self.outlet = StreamOutlet(info)
        elif self.backend == "parallel":
            write, self.device = _parallel(spec)
            self.port = _Port(write, self.pulse_s)
        elif self.backend == "serial":
            write, self.device = _serial(spec)
            self.port = _Port(write, self.pulse_s)
        self.offset_s = clock_offset(clock)
        self.queued: list[tuple[str, int, str]] = []
        self.sent: list[Marker] = []

    def wait_for_consumer(self) -> None:
        """With ``wait_for_consumer_s`` > 0 (LSL), wait for an inlet or stop."""
        timeout = self.spec["wait_for_consumer_s"]
        if self.outlet is None or timeout <= 0:
            return
        if not self.outlet.wait_for_consumers(timeout):
            raise TriggerError(
                f"[triggers] no LSL recorder opened the stream {self.spec['stream_name']!r} "
                f"within wait_for_consumer_s = {timeout:g} s; start the recording first"
            )

    def lsl_time(self, t_session: float) -> float:
        """A session-clock time on the LSL clock."""
        return t_session + self.offset_s

    def queue(self, kind: str, trial: int, block: str) -> None:
        """Send ``kind`` at the next flip (see :meth:`fire`)."""
        self.queued.append((kind, trial, block))

    def fire(self) -> None:
        """Send the queued markers now (called by ``win.callOnFlip``)."""
        from pylsl import local_clock

        now = local_clock()
        for kind, trial, block in self.queued:
            self._send(Marker(kind, self.codes[kind], trial, block, now, None, self.pulse_s))
        self.queued = []

    def flipped(self, onset_s: float) -> None:
        """Give the markers of the last flip their session-clock onset (the flip time)."""
        for m in self.sent:
            if m.onset_s is None:
                m.onset_s = onset_s

    def send_at(self, kind: str, trial: int, block: str, t_session: float,
                t_zero: float) -> None:  # fmt: skip
        """Send ``kind`` now, time-stamped at ``t_session`` (a key-down time)."""
        m = Marker(kind, self.codes[kind], trial, block, self.lsl_time(t_session),
                   t_session - t_zero, self.pulse_s)  # fmt: skip
        self._send(m)

    def _send(self, m: Marker) -> None:
        if self.port is not None:
            try:
                self.port.pulse(m.code)
            except OSError as err:
                raise TriggerError(f"[triggers] {self.backend} port: writing code {m.code} "
                                   f"failed ({err})") from None  # fmt: skip
        if self.outlet is not None:
            self.outlet.push_sample([m.code], m.lsl_time_s)
        self.sent.append(m)

    def take(self) -> list[Marker]:
        """The markers sent since the last call (for the events file)."""
        out, self.sent = self.sent, []
        return out

    def sidecar(self, t_zero: float) -> dict:
        """What the sidecars record: backend, codes, the session start on the LSL clock."""
        out = {k: self.spec[k] for k in ("backend", "codes")}
        out["lsl_clock_at_session_start_s"] = self.lsl_time(t_zero)
        out["session_to_lsl_offset_s"] = self.offset_s
        if self.backend == "lsl":
            out["stream_name"] = self.spec["stream_name"]
        elif self.backend != "none":
            out["pulse_ms"] = self.spec["pulse_ms"]
            parallel = self.backend == "parallel"
            out["device"] = self.spec["address"] if parallel else self.spec["port"]
        return out

    def close(self) -> None:
        if self.port is not None:
            self.port.close()
        if self.device is not None and hasattr(self.device, "close"):
            self.device.close()
        if self.outlet is not None and self.outlet.have_consumers():
            import time

            time.sleep(LINGER_S)  # liblsl sends asynchronously: let the last markers out
        self.outlet = None


class EventsFile:
    """The BIDS ``*_events.tsv`` of a session (markers), appended per trial.

    Parameters
    ----------
    folder : Path
        The session's ``beh`` folder.
    stem : str
        ``sub-P_ses-S_task-T``.
    done : set of str, optional
        Resuming: trial indices already committed; rows of other trials are cut.
    durable : bool
        fsync each append.
    """

    def __init__(self, folder: Path, stem: str, done: set | None = None, durable: bool = True):
        self.path = folder / f"{stem}_events.tsv"
        self.json = folder / f"{stem}_events.json"
        self.durable = durable
        if done is not None and self.path.exists():
            lines = self.path.read_text().splitlines()
            if lines and lines[0].split("\t") == list(EVENT_COLUMNS):
                trial = EVENT_COLUMNS.index("trial")
                keep = lines[:1] + [ln for ln in lines[1:]
                                    if len(ln.split("\t")) == len(EVENT_COLUMNS)
                                    and ln.split("\t")[trial] in done]  # fmt: skip
                with atomic_path(self.path) as tmp:
                    tmp.write_text("".join(ln + "\n" for ln in keep))
        new = not self.path.exists()
        self._f = open(self.path, "a", encoding="utf-8", newline="\n")  # noqa: SIM115
        if new:
            self._append(["\t".join(EVENT_COLUMNS)])

    def _append(self, lines: list[str]) -> None:
        self._f.write("".join(ln + "\n" for ln in lines))
        self._f.flush()
        if self.durable:
            os.fsync(self._f.fileno())

    def write(self, markers: list[Marker]) -> None:
        from experiments.bids import format_value

        self._append(["\t".join(format_value(v) for v in m.row()) for m in markers])

    def write_sidecar(self, triggers: dict) -> None:
        doc = {
            "onset": {"Description": "Flip time of the marked frame (key-down time of a "
                      "response), from the session start (the trial file's clock)",
                      "Units": "s"},
            "duration": {"Description": "Pulse width of a port trigger; 0 for LSL markers",
                         "Units": "s"},
            "trial_type": {"Description": "The marked event", "Levels": {
                "block_start": "first flip of a block's first trial",
                "stimulus_onset": "first stimulus frame", "stimulus_offset":
                "first frame after the stimulus", "response": "the answer's key-down"}},
            "value": {"Description": "The code sent (the design's [triggers] codes)"},
            "trial": {"Description": "Trial index of the trial TSV"},
            "block": {"Description": "Block name of the trial"},
            "lsl_time_s": {"Description": "Timestamp of the marker on the LSL clock "
                           "(pylsl.local_clock) as sent", "Units": "s"},
            "Triggers": triggers,
        }  # fmt: skip
        with atomic_path(self.json) as tmp:
            tmp.write_text(json.dumps(doc, indent=2, default=str) + "\n")

    def close(self) -> None:
        self._f.close()
