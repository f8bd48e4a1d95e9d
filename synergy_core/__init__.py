"""synergy-lab core: motion data, kinematics, synergies, dynamic primitives, crowds.

No rendering and no PsychoPy here; those live in ``stimuli`` and ``experiments``.
"""

from synergy_core.body.motion import Motion
from synergy_core.body.skeleton import Skeleton
from synergy_core.demixing import AnechoicDemixing, ICADemixing, PCADemixing
from synergy_core.demixing.model import SynergyModel
from synergy_core.errors import SynergyError

__all__ = [
    "AnechoicDemixing",
    "ICADemixing",
    "Motion",
    "PCADemixing",
    "Skeleton",
    "SynergyError",
    "SynergyModel",
]
__version__ = "0.1.0"
