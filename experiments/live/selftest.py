"""``synergy experiment timing``: a self-test of the display and of live stimuli.

    synergy experiment timing [--json] [--seconds 2] [--refresh-hz 60] [--window 1024x768]

1. flips an empty window (unpaced) and measures the refresh interval; without vertical
   sync (Xvfb: flips return at once) the loop paces its flips to ``--refresh-hz``;
2. shows live crowds of 1, 16 and 64 online-synthesised walkers (a generated scenario
   of the quick synergy model, coupled all-to-all) as point-light dots and as avatars
   (rendered offscreen and uploaded, and drawn straight into the window) and times the
   flips and the per-frame work: synthesis, drawing, upload;
3. injects a key (xdotool) during a 16-walker trial whose key perturbs one walker and
   reports the latency from the key-down time to the flip of the first refresh that
   shows the perturbation.

``--json`` prints one object with ``frame_interval_ms_median``,
``frame_interval_ms_p99`` and ``dropped_frames`` (every live flip of the test),
``live_frame_ms_{16,64}_{pointlight,avatar}`` (median per-frame work, synthesis +
drawing + upload, ms; avatars rendered offscreen) and ``input_latency_ms``. Without
``--json`` a table splits every condition's work into its three parts. Under Xvfb the
intervals measure our own work, not a display: it has no vertical sync.

:func:`show` is the frame loop used here (DESIGN.md 7, CONTRACTS.md): refresh k of the
stimulus draws content time ``k D``, interactive keys are polled late in the interval
(``draw_lead_s`` before the flip) and passed to ``on_key``.
"""

from __future__ import annotations

import json
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

from synergy_core.atomic import atomic_path
from synergy_core.config import option

#: Unpaced flips for the refresh measurement.
N_REFRESH_FLIPS = 60
#: Walkers per crowd of the test.
SIZES = (1, 16, 64)
#: Scenario of the test crowds: one grid group of the quick model's online walkers.
SCENARIO = """name = "timing-{n}"
description = "Live-timing crowd of {n} online walkers"
duration_s = 10.0
body = "generator:{model}"

[[group]]
name = "crowd"
n = {n}
layout = "grid"
columns = {columns}
spacing_m = 1.5
style = "straight"
goal = "none"
{coupling}
[navigation]
gain_avoid = 0.0
gain_predict = 0.0
"""


def show(win, stim, D: float, vsync: bool, kb=None, stall: tuple[int, float] | None = None,
         prepare: bool = True):  # fmt: skip
    """Present one TrialStimulus from the next refresh on; the flips and content times.

    Parameters
    ----------
    win : psychopy.visual.Window
    stim : TrialStimulus
        Prepared here.
    D : float
        Refresh interval, seconds.
    vsync : bool
        False: flips are paced to ``D`` on the loop's own grid (no vertical sync).
    kb : psychopy.hardware.keyboard.Keyboard, optional
        Polled for ``stim.interactive_keys`` ``stim.draw_lead_s`` before each flip.
    stall : (frame, seconds), optional
        Sleep this long after drawing that frame (a deliberate stall).
    prepare : bool
        Call ``stim.prepare(win)`` first (False: the caller has, with
        ``win.monitorFramePeriod = D``).

    Returns
    -------
    list of (flip_s, content_time_s)
        ``core.getTime()`` right after each flip, and the content time it showed.
    """
    from psychopy import core

    from experiments.timing import next_flip, wait_until

    if prepare:
        win.monitorFramePeriod = D
        stim.prepare(win)
    keys = list(getattr(stim, "interactive_keys", ()))
    seen: set[float] = set()
    flips: list[tuple[float, float]] = []
    win.flip()
    last = core.getTime()
    target = next_flip(core.getTime(), last, D)
    origin = None if vsync else target  # paced flips keep the grid origin + n D
    t0, k = target, 0
    while k * D < stim.duration_s:
        if kb is not None and keys:
            wait_until(target - stim.draw_lead_s, core.getTime)
            for name, t_down in poll_keys(kb, keys, seen):
                stim.on_key(name, t_down, len(flips))
        stim.draw(len(flips), k * D)
        if stall is not None and len(flips) == stall[0]:
            time.sleep(stall[1])
        if not vsync:
            wait_until(target - 0.0005, core.getTime)
        win.flip()
        t = core.getTime()
        if not flips:
            t0 = t if vsync else origin
        flips.append((t, k * D))
        target = next_flip(core.getTime(), t, D, origin)
        k = int(round((target - t0) / D))
    return flips


def poll_keys(kb, keys: list[str], seen: set[float]) -> list[tuple[str, float]]:
    """New key presses (name, key-down time) since the last poll, each reported once.

    PsychoPy 2026.2's ptb Keyboard drops, from ``getKeys(waitRelease=False)``, a key
    pressed and released between two polls; ``waitRelease=True`` reports it (and,
    later, every key the first call already gave). Both are asked; ``seen`` holds the
    key-down times reported so far.
    """
    out = []
    for release in (False, True):
        for key in kb.getKeys(keys, waitRelease=release):
            if key.tDown not in seen:
                seen.add(key.tDown)
                out.append((key.name, key.tDown))
    return out


def crowd_scenario(n: int, folder: Path, model: str = "quick", k: float = 0.5) -> Path:
    """Write the test scenario of ``n`` walkers of ``model`` into ``folder``; its path."""
    path = folder / f"timing-{n}.toml"
    coupling = f'\n[coupling]\ntopology = "all-to-all"\nk = {k}\n' if n > 1 else ""
    text = SCENARIO.format(n=n, columns=int(np.ceil(np.sqrt(n))), coupling=coupling,
                           model=model)  # fmt: skip
    with atomic_path(path) as tmp:  # a full disk names the file
        tmp.write_text(text)
    return path


def _window(size: tuple[int, int]):
    from psychopy import core, monitors, visual

    # real-time priority before the window: llvmpipe's rasteriser threads inherit it
    core.rush(True)

    mon = monitors.Monitor("synergy-timing", width=53.0, distance=60.0, autoLog=False)
    mon.setSizePix(list(size))
    win = visual.Window(size=size, units="pix", monitor=mon, color=(-1, -1, -1), allowGUI=False,
                        checkTiming=False, waitBlanking=True)  # fmt: skip
    return win


def measure(seconds: float = 2.0, refresh_hz: float = 60.0, size=(1024, 768),
            model: str = "quick") -> dict:  # fmt: skip
    """Run the self-test (see the module text); numbers and the per-condition split.

    ``model``: the walkers' SynergyModel file, or "quick" (learned on first use).
    """
    from psychopy import core
    from psychopy.hardware import keyboard

    from experiments.live.stimulus import Field, LiveCrowdStimulus
    from experiments.timing import check_refresh, missed_refreshes

    win = _window(size)
    try:
        times = []
        for _ in range(N_REFRESH_FLIPS):
            win.flip()
            times.append(core.getTime())
        refresh = check_refresh(np.array(times[5:]), refresh_hz, 0.05)
        D = refresh.interval_s
        unpaced = np.diff(times[5:]) * 1e3
        field = Field(size_deg=(24.0, 16.0), azimuth_deg=30.0, elevation_deg=15.0)
        split, intervals, dropped = {}, [], 0
        kb = keyboard.Keyboard(backend="ptb")
        with tempfile.TemporaryDirectory() as tmp:
            for n in SIZES:
                path = crowd_scenario(n, Path(tmp), model)
                for mode, render in (("pointlight", "offscreen"), ("avatar", "offscreen"),
                                     ("avatar", "direct")):  # fmt: skip
                    stim = LiveCrowdStimulus(path, duration_s=seconds, mode=mode, render=render,
                                             fields=(field,))  # fmt: skip
                    flips = show(win, stim, D, refresh.vsync)
                    stim.close()
                    iv = np.diff([f for f, _ in flips])
                    intervals.extend(iv)
                    dropped += sum(missed_refreshes(i, D) for i in iv)
                    split[f"{n}_{mode}_{render}"] = {
                        part: float(np.median(v)) for part, v in stim.frame_ms.items()
                    } | {"frames": len(flips), "interval_ms_median": float(np.median(iv) * 1e3)}
            latency = input_latency(win, kb, crowd_scenario(16, Path(tmp), model), D, refresh.vsync,
                                    field, seconds)  # fmt: skip
    finally:
        win.close()
    work = {key: v["synthesis"] + v["drawing"] + v["upload"] for key, v in split.items()}
    intervals_ms = np.asarray(intervals) * 1e3
    result = {
        "frame_interval_ms_median": float(np.median(intervals_ms)),
        "frame_interval_ms_p99": float(np.percentile(intervals_ms, 99)),
        "dropped_frames": int(dropped),
        "live_frame_ms_16_pointlight": work["16_pointlight_offscreen"],
        "live_frame_ms_64_pointlight": work["64_pointlight_offscreen"],
        "live_frame_ms_16_avatar": work["16_avatar_offscreen"],
        "live_frame_ms_64_avatar": work["64_avatar_offscreen"],
        "input_latency_ms": latency,
    }
    display = {"refresh_hz_measured": refresh.measured_hz, "vsync": refresh.vsync,
               "interval_ms": D * 1e3,
               "unpaced_flip_ms_median": float(np.median(unpaced))}  # fmt: skip
    return {"result": result, "split": split, "display": display}


def input_latency(win, kb, scenario: Path, D: float, vsync: bool, field, seconds: float):
    """Key-down to effect flip, ms: a key typed by xdotool perturbs one walker."""
    from experiments.live.stimulus import Interaction, LiveCrowdStimulus

    stim = LiveCrowdStimulus(scenario, duration_s=seconds, fields=(field,),
                             interactions=(Interaction("space", "perturb", avatar=0),))  # fmt: skip
    win.monitorFramePeriod = D
    stim.prepare(win)
    kb.clearEvents()
    subprocess.Popen(["xdotool", "sleep", f"{seconds / 2:.3f}", "key", "space"],
                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    show(win, stim, D, vsync, kb=kb, prepare=False)
    stim.close()
    return stim.extra_columns()["input_latency_ms"]


def register(sub) -> None:
    """Add ``timing`` to the ``synergy experiment`` subcommands."""
    p = sub.add_parser(
        "timing", help="self-test: flips, live walkers' per-frame work, input latency"
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--seconds", type=option(0.0, 600.0, lo_open=True), default=2.0,
                   help="seconds per condition, up to 600 (default 2)")
    p.add_argument("--refresh-hz", type=option(1.0, 480.0), default=60.0,
                   help="the display's rate; pacing rate without vsync (default 60)")
    p.add_argument("--window", default="1024x768", help="window size WxH (default 1024x768)")
    p.add_argument("--model", default="quick",
                   help="SynergyModel file of the walkers (default: the quick model, learned)")
    p.set_defaults(func=_run)


def _run(args) -> int:
    from experiments.xvfb import display_or_xvfb
    from synergy_core import SynergyError

    w, _, h = args.window.partition("x")
    if not (w.isdigit() and h.isdigit()) or args.seconds <= 0 or args.refresh_hz <= 0:
        raise SynergyError("--window must be WxH pixels, --seconds and --refresh-hz positive")
    with display_or_xvfb():
        out = measure(args.seconds, args.refresh_hz, (int(w), int(h)), args.model)
    if args.json:
        print(json.dumps(out["result"]))
        return 0
    d = out["display"]
    print(f"display: measured {d['refresh_hz_measured']:.1f} Hz, vsync {d['vsync']}, "
          f"interval used {d['interval_ms']:.3f} ms"
          + ("" if d["vsync"] else " (no vertical sync: intervals measure our work)"))  # fmt: skip
    print(f"{'condition':30s} {'synthesis':>9s} {'drawing':>9s} {'upload':>9s} {'interval':>9s}")
    for key, v in out["split"].items():
        print(f"{key:30s} {v['synthesis']:9.2f} {v['drawing']:9.2f} {v['upload']:9.2f} "
              f"{v['interval_ms_median']:9.2f}")  # fmt: skip
    for key, value in out["result"].items():
        print(f"{key}: {value}")
    return 0
