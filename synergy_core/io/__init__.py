"""Readers and writers of motion data, and the datasets fetched from the package registry.

- :mod:`~synergy_core.io.readers`: :func:`read_motion` reads one file (BVH, DeepMimic JSON);
- :mod:`~synergy_core.io.bvh`, :mod:`~synergy_core.io.bvh_writer`, :mod:`~synergy_core.io.c3d`,
  :mod:`~synergy_core.io.deepmimic`, :mod:`~synergy_core.io.asfamc`: the formats (DESIGN.md 1);
- :mod:`~synergy_core.io.plugingait`: Plug-in Gait markers -> joint-centre motions;
- :mod:`~synergy_core.io.datasets`: pinned datasets (``datasets.toml``), fetched, cached and
  SHA-256 checked; :func:`load_source` takes a dataset name, a file or a folder.
"""

from synergy_core.io.datasets import load_dataset, load_source
from synergy_core.io.readers import read_motion

__all__ = ["load_dataset", "load_source", "read_motion"]
