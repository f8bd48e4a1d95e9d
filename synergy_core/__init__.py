"""synergy-lab core: motion data, kinematics, synergies, dynamic primitives, crowds.

No rendering and no PsychoPy here; those live in ``stimuli`` and ``experiments``.
The names below are imported on first use (PEP 562), so that ``import synergy_core``
stays light: scikit-learn, SciPy and numba load with the parts that need them.
"""

from importlib import import_module

_LAZY = {
    "AnechoicDemixing": "synergy_core.demixing",
    "ICADemixing": "synergy_core.demixing",
    "Motion": "synergy_core.body.motion",
    "PCADemixing": "synergy_core.demixing",
    "Skeleton": "synergy_core.body.skeleton",
    "SynergyError": "synergy_core.errors",
    "SynergyModel": "synergy_core.demixing.model",
}

__all__ = sorted(_LAZY)
__version__ = "0.1.0"


def __getattr__(name: str):
    if name in _LAZY:
        value = getattr(import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'synergy_core' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
