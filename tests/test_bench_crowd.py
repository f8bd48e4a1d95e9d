"""``synergy bench crowd --json``: the output contract, on small crowds."""

import json

from synergy_core.cli import main


def test_bench_crowd_json_contract(capsys):
    argv = ["bench", "crowd", "--avatars", "64,256", "--steps", "2", "--repeats", "1"]
    assert main([*argv, "--rss-avatars", "256", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    n = report["realtime_avatars_60hz"]
    assert isinstance(n, int) and n >= 256  # measured by running it, not extrapolated
    assert str(n) in report["step_ms"] and report["step_ms"][str(n)] <= 1e3 / 60
    assert {"64", "256"} <= set(report["step_ms"]) and len(report["step_ms"]) > 2
    assert all(v > 0 for v in report["wall_step_ms"].values())
    assert isinstance(report["growth_exponent"], float)
    assert report["peak_rss_mb"] > 50 and report["rss_avatars"] == 256


def test_bench_crowd_bad_sizes_are_one_clear_error(capsys):
    assert main(["bench", "crowd", "--avatars", "10,x"]) == 2
    assert "--avatars" in capsys.readouterr().err


def test_bench_crowd_without_the_memory_run(capsys):
    argv = ["bench", "crowd", "--avatars", "64,128", "--steps", "1", "--repeats", "1"]
    assert main([*argv, "--rss-avatars", "0", "--json"]) == 0  # "0: skip", as --help says
    report = json.loads(capsys.readouterr().out)
    assert report["peak_rss_mb"] is None and report["rss_avatars"] is None
