"""Calibrated displays: the monitor TOML, its checks, PsychoPy's Monitor and the gamma.

The gamma table is synthetic (``lab_support``: luminances of a display of known gamma),
the ground truth the fitted gamma and the luminance -> colour -> luminance round trip are
checked against.
"""

from __future__ import annotations

import numpy as np
import pytest
from lab_support import GAMMA, LUM_MAX, LUM_MIN, lab_design, monitor_text
from xvfb_display import xvfb_display  # noqa: F401

from experiments.monitor import MonitorError, load_monitor
from synergy_core.cli import main


@pytest.mark.parametrize(
    "replace,key",
    [
        ({"width_cm = 53.0": "width_cm = 53.0\nheight = 3"}, "[monitor.height] unknown key"),
        ({"width_cm = 53.0\n": ""}, "[monitor.width_cm] missing"),
        ({"distance_cm = 57.0": "distance_cm = -5.0"}, "[monitor.distance_cm]"),
        ({"distance_cm = 57.0": 'distance_cm = "far"'}, "[monitor.distance_cm] must be a number"),
        ({"[1920, 1080]": "[1920]"}, "[monitor.resolution] must be [width, height]"),
        ({"[1920, 1080]": "[1920.5, 1080]"}, "[monitor.resolution]"),
        ({"resolution": "gamma = 2.2\nresolution"}, "[monitor.gamma] give either gamma"),
        ({"levels = [0.000000,": "levels = [0.1,"}, "[monitor.gamma_table.levels] must start"),
        ({"luminance = [0.400000,": "luminance = [200.0,"}, "[monitor.gamma_table.luminance]"),
        ({"resolution": "max_luminance_cd_m2 = 50.0\nresolution"},
         "[monitor.max_luminance_cd_m2] 50"),
    ],
)  # fmt: skip
def test_bad_monitor_file_is_refused_with_one_line(tmp_path, capsys, replace, key):
    design = lab_design(tmp_path, "")
    mon = tmp_path / "lab-monitor.toml"
    mon.write_text(monitor_text(**replace))
    with pytest.raises(MonitorError) as err:
        load_monitor(mon)
    assert str(mon) in str(err.value) and key in str(err.value)
    assert main(["experiment", "check", str(design)]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and "[display.monitor]" in lines[0] and key in lines[0]


def test_gamma_number_file_needs_the_luminance_range_and_serves_the_renderer(tmp_path):
    from stimuli.monitor import load_monitor as load_for_renderer

    mon = tmp_path / "m.toml"
    mon.write_text('[monitor]\nwidth_cm = 40.0\ndistance_cm = 60.0\nresolution = [800, 600]\n'
                   "gamma = 2.2\nmax_luminance_cd_m2 = 90.0\n")  # fmt: skip
    with pytest.raises(MonitorError, match=r"\[monitor.min_luminance_cd_m2\] missing"):
        load_monitor(mon)
    mon.write_text(mon.read_text() + "min_luminance_cd_m2 = 0.5\n")
    spec = load_monitor(mon)
    assert spec.gamma == 2.2 and spec.name == "m" and spec.table is None
    renderer = load_for_renderer(mon)  # the same file, read by `stimuli render --monitor`
    for lum in (0.5, 10.0, 45.0, 90.0):  # same gamma model: same level (0..255)
        assert renderer.level_of(lum) == round(255 * (spec.colour(lum) + 1) / 2)


def test_gamma_table_feeds_psychopy_monitor_and_round_trips(tmp_path):
    mon_path = tmp_path / "lab.toml"
    mon_path.write_text(monitor_text())
    spec = load_monitor(mon_path)
    assert spec.gamma == pytest.approx(GAMMA, abs=0.01)  # PsychoPy's GammaCalculator fit
    assert (spec.luminance_min, spec.luminance_max) == pytest.approx((LUM_MIN, LUM_MAX))
    mon = spec.monitor()
    assert mon.getWidth() == 53.0 and mon.getDistance() == 57.0
    assert list(mon.getSizePix()) == [1920, 1080]
    grid = mon.getGammaGrid()
    assert grid[0, :3] == pytest.approx([LUM_MIN, LUM_MAX, spec.gamma])
    # luminance -> colour value (lineariseLums) -> luminance (gammaFun): round trip
    lums = np.linspace(LUM_MIN, LUM_MAX, 25)
    colours = [spec.colour(float(v), mon) for v in lums]
    assert colours[0] == pytest.approx(-1.0) and colours[-1] == pytest.approx(1.0)
    assert np.all(np.diff(colours) > 0)
    back = [spec.luminance(c) for c in colours]
    assert back == pytest.approx(list(lums), rel=1e-5, abs=1e-5)
    # against the ground truth display: the colour of each measured luminance is its level
    levels, measured = spec.table
    for level, lum in zip(levels, measured, strict=True):
        assert (spec.colour(lum, mon) + 1) / 2 == pytest.approx(level, abs=2e-3)
    # a uniform 50 cd/m^2 is not a colour value of 0 on a gamma display
    assert spec.colour(50.0, mon) != pytest.approx(2 * 50 / LUM_MAX - 1, abs=0.05)
    with pytest.raises(MonitorError, match=r"500.0 cd/m\^2 is outside this monitor's range"):
        spec.colour(500.0, mon)


def test_design_check_reads_the_monitor_file(tmp_path, capsys):
    design = lab_design(tmp_path, '[triggers]\nbackend = "lsl"\ncodes = { onset = 9 }\n'
                        '[eyetracking]\ndevice = "mousegaze"\nmax_tries = 2\n')  # fmt: skip
    assert main(["experiment", "check", str(design)]) == 0
    printed = capsys.readouterr().out
    assert "markers: LSL stream 'synergy-markers' (codes onset 9, offset 2" in printed
    assert "eye tracking: mousegaze, calibration before each block" in printed
    assert "2 tries" in printed
    assert f"monitor: testlab (lab-monitor.toml), 53 cm at 57 cm, 1920x1080, gamma {GAMMA:.2f}" \
        in printed  # fmt: skip
    from experiments.design import load

    d = load(design)
    assert d.monitor.name == "testlab" and d.monitor.sidecar()["gamma_table"]["levels"][-1] == 1
    (tmp_path / "lab-monitor.toml").unlink()
    assert main(["experiment", "check", str(design)]) == 2
    assert "monitor file not found" in capsys.readouterr().err


def test_dot_luminance_needs_a_monitor_and_its_range(tmp_path, capsys):
    design = lab_design(tmp_path, "")
    for value, key in (("30.0", None), ("500.0", "outside this monitor's range")):
        assert main(["experiment", "check", str(design), "--set",
                     f"display.dot_luminance_cd_m2={value}"]) == (0 if key is None else 2)
        if key:
            assert key in capsys.readouterr().err
    assert main(["experiment", "check", str(design), "--set", 'display.monitor=""', "--set",
                 "display.dot_luminance_cd_m2=30.0"]) == 2  # fmt: skip
    assert "needs [display] monitor" in capsys.readouterr().err


def test_live_point_light_dots_show_their_luminance(tmp_path, xvfb_display):  # noqa: F811
    """A live crowd session (point lights) with dot_luminance_cd_m2 = 30 on the gamma-2.3
    monitor: the screen (grabbed from Xvfb) shows the dots at the level of 30 cd/m^2."""
    import os
    import subprocess

    from experiments_support import ROOT, SYNERGY
    from PIL import ImageGrab

    text = (ROOT / "experiments" / "crowd-synchrony.toml").read_text()
    for many in ("repeats = 4", "repeats = 3", "repeats = 2"):
        text = text.replace(many, "repeats = 1")
    design = tmp_path / "dots.toml"
    design.write_text(text)
    (tmp_path / "lab-monitor.toml").write_text(monitor_text())
    out = tmp_path / "data"
    proc = subprocess.Popen([*SYNERGY, "experiment", "run", str(design), "--participant", "1",
                             "--out", str(out), "--window", "640x480", "--simulate", "2",
                             "--set", 'display.monitor="lab-monitor.toml"',
                             "--set", "display.dot_luminance_cd_m2=30.0",
                             "--set", "stimuli.live.duration_s=1.5",
                             "--set", "timeline.response_window_s=1.0"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip
    maxima = []
    try:
        while proc.poll() is None:
            shot = np.asarray(ImageGrab.grab(bbox=(640, 300, 1280, 780),
                                             xdisplay=os.environ["DISPLAY"]).convert("L"))
            top = int(shot.max())
            maxima.append((top, int((shot == top).sum())))
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err[-3000:]
    spec = load_monitor(tmp_path / "lab-monitor.toml")
    level = round(255 * (spec.colour(30.0) + 1) / 2)
    assert 120 < level < 160  # 30 of 118 cd/m^2 at gamma 2.3: far from white (255)
    dots = [(top, n) for top, n in maxima if abs(top - level) <= 1 and n >= 20]
    assert len(dots) >= 3, maxima  # stimulus frames: the brightest pixels are the dots
    import json

    beh = next((out / "sub-1" / "ses-1" / "beh").glob("*_beh.json"))
    meta = json.loads(beh.read_text())["Display"]
    assert meta["dot_luminance_cd_m2"] == 30.0
    assert meta["dot_colour_rgb"] == pytest.approx([spec.colour(30.0)] * 3)
    assert meta["monitor"]["name"] == "testlab"


def test_full_screen_of_another_resolution_stops_the_session(tmp_path, xvfb_display):  # noqa: F811
    """The Xvfb screen is 1920x1080; a monitor file saying 1280x1024 would put every size in
    degrees wrong: one line, exit 2."""
    from experiments_support import synergy

    design = lab_design(tmp_path, "")
    (tmp_path / "lab-monitor.toml").write_text(monitor_text(**{"[1920, 1080]": "[1280, 1024]"}))
    run = synergy("experiment", "run", design, "--participant", "1", "--out", tmp_path / "d",
                  "--simulate", "1", "--window", "fullscreen")  # fmt: skip
    assert run.returncode == 2, run.stderr[-2000:]
    last = run.stderr.strip().splitlines()[-1]
    assert "[monitor.resolution] is 1280x1024 but the screen is 1920x1080" in last
