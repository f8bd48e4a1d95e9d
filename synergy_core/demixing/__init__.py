"""Learning synergies: anechoic demixing and its PCA / ICA baselines (DESIGN.md 2)."""

from synergy_core.demixing.anechoic import AnechoicDemixing
from synergy_core.demixing.base import RowFit
from synergy_core.demixing.baselines import ICADemixing, PCADemixing
from synergy_core.demixing.quality import explained_variance, quality
from synergy_core.demixing.validation import DemixingInputError

__all__ = [
    "AnechoicDemixing",
    "DemixingInputError",
    "ICADemixing",
    "PCADemixing",
    "RowFit",
    "explained_variance",
    "quality",
]
