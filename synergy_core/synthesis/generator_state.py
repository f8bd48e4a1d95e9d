"""An online generator's complete dynamic state: copied, restored, saved as ``.npz``.

:class:`GeneratorState` is the part of :class:`~synergy_core.synthesis.generator.OnlineGenerator`
that saves and restores everything the next step depends on (oscillators, attractor, style
parameters, root), so that a run can be paused and resumed exactly.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from synergy_core.atomic import atomic_path
from synergy_core.errors import SynthesisError

#: Key in the state -> attribute of the generator and its dtype, in the saved order.
STATE_ARRAYS: tuple[tuple[str, str, type], ...] = (
    ("osc", "osc", float),
    ("omega0", "_omega0", float),
    ("speed", "_speed", float),
    ("frequency", "_frequency", float),
    ("means", "means", float),
    ("weights", "weights", float),
    ("phi", "phi", float),
    ("one_shot_weights", "_one_shot_weights", float),
    ("one_shot_shift", "_one_shot_shift", float),
    ("one_shot_rest", "_one_shot_rest", float),
    ("attractor", "attractor", float),
    ("style_a", "_style_a", np.intp),
    ("style_b", "_style_b", np.intp),
    ("eta", "_eta", float),
    ("u", "_u", float),
    ("pulse", "_pulse", float),
)


class GeneratorState:
    """State save/restore of :class:`~synergy_core.synthesis.generator.OnlineGenerator`."""

    def state_dict(self) -> dict[str, np.ndarray]:
        """Copy of the complete dynamic state (oscillators, attractor, style, root)."""
        state = {"time": np.array(self.time)}
        state.update({key: getattr(self, attr).copy() for key, attr, _ in STATE_ARRAYS})
        state.update({f"planter.{k}": v for k, v in self.planter.state_dict().items()})
        return state

    def load_state_dict(self, state: dict[str, np.ndarray]) -> None:
        """Restore a state from :meth:`state_dict` (or :meth:`load_state`)."""
        if np.shape(state["osc"]) != self.osc.shape:
            raise SynthesisError(
                f"state holds oscillators of shape {np.shape(state['osc'])}, "
                f"this generator has {self.osc.shape}"
            )
        self.time = float(state["time"])
        for key, attr, dtype in STATE_ARRAYS:
            setattr(self, attr, np.array(state[key], dtype))
        self._phi_cells = self.mapping.table_phases(self.phi)
        self.planter.load_state_dict(
            {k[len("planter.") :]: v for k, v in state.items() if k.startswith("planter.")}
        )

    def save_state(self, path: str | Path) -> None:
        """Write the state to an ``.npz`` file atomically."""
        with atomic_path(path) as tmp, open(tmp, "wb") as fh:
            np.savez(fh, **self.state_dict())

    def load_state(self, path: str | Path) -> None:
        """Read a state written by :meth:`save_state`."""
        try:
            with np.load(path, allow_pickle=False) as data:
                state = {k: data[k] for k in data.files}
        except (OSError, ValueError) as err:
            raise SynthesisError(f"cannot read generator state {path}: {err}") from None
        missing = {"osc", "time", "attractor"} - set(state)
        if missing:
            raise SynthesisError(f"{path} is not a generator state (missing {sorted(missing)})")
        self.load_state_dict(state)
