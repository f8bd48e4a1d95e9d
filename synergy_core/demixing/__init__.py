"""Learning synergies: anechoic demixing and its PCA / ICA baselines (DESIGN.md 2).

The estimators are imported on first use (PEP 562): they stand on scikit-learn.
"""

from importlib import import_module

_LAZY = {
    "AnechoicDemixing": "synergy_core.demixing.anechoic",
    "DemixingInputError": "synergy_core.demixing.validation",
    "ICADemixing": "synergy_core.demixing.baselines",
    "PCADemixing": "synergy_core.demixing.baselines",
    "RowFit": "synergy_core.demixing.base",
    "explained_variance": "synergy_core.demixing.quality",
    "quality": "synergy_core.demixing.quality",
}

__all__ = sorted(_LAZY)


def __getattr__(name: str):
    if name in _LAZY:
        value = getattr(import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'synergy_core.demixing' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
