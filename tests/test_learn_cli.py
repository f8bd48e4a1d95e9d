"""``synergy learn`` and ``synergy bench learn`` on the real DeepMimic clips (small sizes)."""

from __future__ import annotations

import json

import pandas as pd
import pytest

from synergy_core import SynergyModel
from synergy_core.cli import main
from synergy_core.cli.learn import parse_range


def test_learn_writes_table_plot_and_both_models(tmp_path, capsys):
    out = tmp_path / "model"
    rc = main(["learn", "--dataset", "deepmimic", "--sources", "1", "--out", str(out),
               "--restarts", "1", "--model-sources", "1"])
    assert rc == 0
    table = pd.read_csv(out / "comparison.csv")
    assert list(table.columns) == ["method", "n_sources", "split", "q", "explained_variance"]
    assert set(table["method"]) == {"anechoic", "pca", "ica"}
    assert set(table["split"]) == {"fit", "heldout_style"}
    assert len(table) == 3 * 1 * 2
    assert ((table["q"] <= 1) & (table["explained_variance"] <= 1)).all()
    fit = table[table["split"] == "fit"].set_index(["method", "n_sources"])["q"]
    assert fit["anechoic", 1] > fit["pca", 1]
    assert (out / "comparison.png").stat().st_size > 1000
    anechoic = SynergyModel.load(out / "anechoic")
    pca = SynergyModel.load(out / "pca.npz")
    assert anechoic.method == "anechoic" and pca.method == "pca"
    assert anechoic.periodic.tolist() == [True, False]  # one periodic + the one-shot source
    assert "humanoid3d_punch" in anechoic.styles and pca.styles == anechoic.styles
    assert pca.provenance["q_fit"] >= anechoic.provenance["q_fit"]
    assert anechoic.provenance["dataset"] == "deepmimic"
    printed = capsys.readouterr().out
    assert "humanoid3d_kick:" in printed and "pca model:" in printed


def test_learn_rejects_a_bad_range(tmp_path, capsys):
    assert main(["learn", "--sources", "0-2", "--out", str(tmp_path)]) == 2
    assert "--sources" in capsys.readouterr().err
    with pytest.raises(Exception, match="cannot read"):
        parse_range("one")
    assert parse_range("1-3,5") == [1, 2, 3, 5]


def test_bench_learn_json(capsys):
    assert main(["bench", "learn", "--sources", "1", "--repeats", "1", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert set(report["median_fit_s"]) == {"anechoic", "pca", "ica"}
    assert report["ratio_to_pca"]["pca"]["1"] == 1.0
    assert report["median_fit_s"]["anechoic"]["1"] > 0 and report["threads"] == 1
    fit = report["anechoic_fits"]["1"]
    assert report["converged"]["1"] is fit["converged"] and 0 <= fit["restarts_converged"] <= 3
