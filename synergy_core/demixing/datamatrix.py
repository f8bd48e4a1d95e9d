"""The data matrix of demixing: rows (style, degree of freedom), columns time.

Built from the gait cycles of :func:`synergy_core.body.gait.cycle_set` (each style's cycles
averaged) and from one-shot trials (:func:`synergy_core.body.gait.one_shot_trial`). Rows
are ordered style by style, DOF by DOF within a style, so the weights of a model
reshape to (S, D, n).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from synergy_core.demixing.validation import DemixingInputError

MOVING = 1e-9  # a row whose range is below this (radians) does not move


@dataclass(frozen=True)
class StyleMatrix:
    """Trials of several styles on common DOFs and a common number of samples.

    Attributes
    ----------
    trials : ndarray, shape (S, T, D)
        Joint angles (radians) per style, T samples (one gait cycle or one trial).
    styles : list of str, length S
    dof_labels : list of str, length D
    period_s : ndarray, shape (S,)
        Duration of the T samples of each style (gait-cycle period or trial length), s.
    """

    trials: np.ndarray
    styles: list[str]
    dof_labels: list[str]
    period_s: np.ndarray

    def __post_init__(self) -> None:
        S, _, D = self.trials.shape
        if len(self.styles) != S or len(self.dof_labels) != D or np.shape(self.period_s) != (S,):
            raise DemixingInputError(
                f"trials {self.trials.shape} do not match {len(self.styles)} styles, "
                f"{len(self.dof_labels)} DOF labels and period_s {np.shape(self.period_s)}"
            )
        if len(set(self.styles)) != S:
            raise DemixingInputError(f"style names must be unique, got {self.styles}")

    @property
    def T(self) -> int:
        return self.trials.shape[1]

    @property
    def X(self) -> np.ndarray:
        """The data matrix, shape (S * D, T): row s * D + d is DOF d of style s."""
        S, T, D = self.trials.shape
        return self.trials.transpose(0, 2, 1).reshape(S * D, T)

    @property
    def active(self) -> np.ndarray:
        """Rows that move, shape (S * D,) bool; constant rows are left out of fits."""
        return np.ptp(self.X, axis=1) > MOVING

    @property
    def row_labels(self) -> list[str]:
        """``"style/dof"`` of every row."""
        return [f"{s}/{d}" for s in self.styles for d in self.dof_labels]

    def subset(self, styles: list[str]) -> StyleMatrix:
        """The matrix of some styles, in the given order."""
        index = [self.style_index(s) for s in styles]
        return StyleMatrix(self.trials[index], list(styles), self.dof_labels, self.period_s[index])

    def style_index(self, style: str) -> int:
        try:
            return self.styles.index(style)
        except ValueError:
            raise DemixingInputError(
                f"no style {style!r}; styles are {', '.join(self.styles)}"
            ) from None

    def concat(self, other: StyleMatrix) -> StyleMatrix:
        """Styles of both matrices (same DOFs and T)."""
        if other.dof_labels != self.dof_labels or other.T != self.T:
            raise DemixingInputError("matrices to join must share DOF labels and T")
        return StyleMatrix(
            np.concatenate([self.trials, other.trials]),
            self.styles + other.styles,
            self.dof_labels,
            np.concatenate([self.period_s, other.period_s]),
        )

    @classmethod
    def from_cycle_set(cls, cycles, by: str = "style", mask=None) -> StyleMatrix:
        """Average the cycles of each group into one trial.

        Parameters
        ----------
        cycles : synergy_core.body.gait.CycleSet
        by : str
            Column of ``cycles.table`` that names the styles ("style" or "clip").
        mask : array_like of bool, shape (n_cycles,), optional
            Cycles to use (e.g. the training cycles of a held-out split).
        """
        table = cycles.table
        if by not in table.columns:
            raise DemixingInputError(f"cycle table has no column {by!r}")
        use = np.ones(len(table), bool) if mask is None else np.asarray(mask, bool)
        names = table[by].to_numpy()
        styles = list(dict.fromkeys(names[use]))
        if not styles:
            raise DemixingInputError("no cycles selected")
        groups = [use & (names == s) for s in styles]
        trials = np.stack([cycles.angles[g].mean(axis=0) for g in groups])
        period = np.array([table["period_s"].to_numpy()[g].mean() for g in groups])
        return cls(trials, [str(s) for s in styles], list(cycles.dof_labels), period)

    @classmethod
    def each_cycle(cls, cycles, mask, by: str = "style") -> StyleMatrix:
        """Every selected cycle as its own trial, named ``"<style>#<cycle index>"``."""
        index = np.flatnonzero(np.asarray(mask, bool))
        names = [f"{cycles.table[by].iloc[i]}#{i}" for i in index]
        period = cycles.table["period_s"].to_numpy()[index]
        return cls(cycles.angles[index], names, list(cycles.dof_labels), period)

    @classmethod
    def from_trials(
        cls, trials: dict[str, np.ndarray], dof_labels: list[str], period_s: dict[str, float]
    ) -> StyleMatrix:
        """One-shot trials, name -> array (T, D) (:func:`synergy_core.body.gait.one_shot_trial`)."""
        names = list(trials)
        return cls(
            np.stack([np.asarray(trials[n], float) for n in names]),
            names,
            list(dof_labels),
            np.array([float(period_s[n]) for n in names]),
        )


def holdout_mask(cycles, by: str = "style", every: int = 4) -> np.ndarray:
    """Cycles held out for the heldout_cycle split: every ``every``-th cycle of a style.

    Styles with fewer than ``every`` cycles keep all of theirs for fitting.

    Returns
    -------
    ndarray of bool, shape (n_cycles,)
        True for held-out cycles.
    """
    names = cycles.table[by].to_numpy()
    held = np.zeros(len(names), bool)
    for s in dict.fromkeys(names):
        idx = np.flatnonzero(names == s)
        if idx.size >= every:
            held[idx[every - 1 :: every]] = True
    return held
