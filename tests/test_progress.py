"""Long work shows progress and an estimate (issue 13): learn, synthesize, contraction and
stimuli render print ``done of total (%), elapsed, about ... left`` lines to standard error,
at most one per :data:`synergy_core.cli.progress.EVERY_S`, never on standard output.

The tests set that interval to 0 so that a small request shows its lines; one test
keeps the real interval and checks the throttle.
"""

from __future__ import annotations

import io
import json
import re

import pytest
from synth_support import gait_model

from synergy_core.cli import main, progress
from synergy_core.cli.progress import Progress, counted

LINE = re.compile(r"^(?P<what>.+): (?P<done>\d+) of (?P<total>\d+) \(\d+ %\), "
                  r"\d+ s elapsed, about \d+ (s|min \d\d s) left$")  # fmt: skip


def _progress_lines(err: str, what: str) -> list[re.Match]:
    found = [LINE.match(line) for line in err.splitlines()]
    found = [m for m in found if m is not None and m["what"].startswith(what)]
    assert found, f"no progress line for {what!r} in:\n{err}"
    for m in found:
        assert 0 < int(m["done"]) <= int(m["total"])
    return found


@pytest.fixture
def every_line(monkeypatch):
    monkeypatch.setattr(progress, "EVERY_S", 0.0)


def test_progress_is_throttled_and_counted_closes_its_source():
    out = io.StringIO()
    ticks = Progress("steps", stream=out, every_s=3600.0)
    for done in range(1, 1000):
        ticks(done, 1000)
    assert out.getvalue() == ""  # within the interval: nothing
    closed = []

    def source():
        try:
            yield from range(5)
        finally:
            closed.append(True)

    shown = counted(source(), 5, Progress("items", stream=out, every_s=0.0))
    assert [next(shown), next(shown)] == [0, 1]  # the first one counted
    shown.close()
    assert closed == [True]
    assert _progress_lines(out.getvalue(), "items")[0]["done"] == "1"


def test_contraction_json_stays_one_object_and_progress_goes_to_stderr(every_line, capsys):
    assert main(["contraction", "--topology", "ring", "--n", "100", "--k", "0.3", "--json"]) == 0
    captured = capsys.readouterr()
    assert json.loads(captured.out)["n"] == 100  # stdout: the JSON object only
    lines = _progress_lines(captured.err, "eigenvalue problems of 100 x 100")
    assert len(lines) >= 5  # lambda2, mu, the bound's bracket and Brent steps


def test_contraction_refuses_what_would_not_fit_in_memory(monkeypatch, capsys):
    from synergy_core import config

    monkeypatch.setattr(config, "available_bytes", lambda: 2**30)  # 1 GiB free
    assert main(["contraction", "--topology", "ring", "--n", "10000", "--k", "1"]) == 2
    err = capsys.readouterr().err
    assert "a contraction analysis of 10000 avatars would need 4.47 GiB" in err
    assert "1 GiB is available" in err


def test_synthesize_shows_the_steps_of_both_runs(every_line, tmp_path, capsys):
    gait_model().save(tmp_path / "anechoic")
    out = tmp_path / "seq.bvh"
    assert main(["synthesize", str(tmp_path / "anechoic.npz"), "--sequence", "walk",
                 "--seconds", "2", "--fps", "120", "--out", str(out)]) == 0  # fmt: skip
    lines = _progress_lines(capsys.readouterr().err, "synthesis steps")
    assert {int(m["total"]) for m in lines} == {240 + 480}  # dt and dt / 2
    assert int(lines[-1]["done"]) > 240  # into the second run


def test_synthesize_refuses_what_would_not_fit_in_memory(tmp_path, capsys):
    gait_model().save(tmp_path / "anechoic")
    code = main(["synthesize", str(tmp_path / "anechoic.npz"), "--seconds", "86400",
                 "--fps", "1000", "--out", str(tmp_path / "s.bvh")])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2
    assert re.search(r"--seconds 86400 at --fps 1000 \(8.64e\+07 steps\) would need [\d.e+]+ GiB",
                     err)  # fmt: skip
    assert sorted(p.name for p in tmp_path.iterdir()) == ["anechoic.json", "anechoic.npz"]


def test_learn_shows_the_fits(every_line, tmp_path, capsys):
    assert main(["learn", "--sources", "1", "--restarts", "1", "--model-sources", "1",
                 "--no-heldout-style", "--processes", "1", "--out", str(tmp_path)]) == 0
    lines = _progress_lines(capsys.readouterr().err, "fits (method x sources")
    assert [int(m["done"]) for m in lines] == [1, 2, 3]  # anechoic, pca, ica at n = 1
    assert {int(m["total"]) for m in lines} == {3}


@pytest.mark.render
def test_render_shows_the_frames(every_line, tmp_path, capsys):
    argv = ["stimuli", "render", "deepmimic:walker/0walk_forward", "--mode", "pointlight",
            "--size", "32x32", "--duration", "0.5", "--fps", "20", "--antialias", "none",
            "--out", str(tmp_path / "walk.mp4")]  # fmt: skip
    assert main(argv) == 0
    lines = _progress_lines(capsys.readouterr().err, "frames rendered")
    assert [int(m["done"]) for m in lines] == list(range(1, 11))
    assert {int(m["total"]) for m in lines} == {10}
