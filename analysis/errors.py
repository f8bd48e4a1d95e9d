"""Error type of the analysis package."""

from synergy_core.errors import SynergyError


class AnalysisError(SynergyError, ValueError):
    """Bad input to an analysis: the message names the file, column, key or option."""
