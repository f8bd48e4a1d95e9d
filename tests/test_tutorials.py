"""The tutorials run and show what their text says."""

import re
import runpy
from pathlib import Path

import pytest

TUTORIALS = Path(__file__).parent.parent / "tutorials"

pytestmark = pytest.mark.render


def test_from_mocap_to_crowd(tmp_path, capsys):
    module = runpy.run_path(str(TUTORIALS / "from_mocap_to_crowd.py"))
    module["main"](tmp_path)
    out = capsys.readouterr().out
    q = re.search(r"anechoic ([\d.]+), PCA ([\d.]+)", out)
    assert float(q.group(1)) > float(q.group(2))
    R = [float(r) for r in re.findall(r"phase dispersion R = ([\d.]+)", out)]
    assert R[0] > 0.3 and R[-1] < 0.1  # the coupled walkers fall in step
    assert (tmp_path / "tutorial-crowd.png").stat().st_size > 0
    assert (tmp_path / "tutorial-model.npz").is_file()
