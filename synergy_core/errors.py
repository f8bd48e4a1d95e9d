"""Error types. Every error that bad input can cause is a :class:`SynergyError`."""


class SynergyError(Exception):
    """Base class of every error synergy-lab raises on bad input or bad state."""


class DataFormatError(SynergyError, ValueError):
    """A motion file is malformed. The message names the file and the line or frame."""


class DatasetError(SynergyError, RuntimeError):
    """A dataset could not be fetched, extracted or verified."""


class ModelFileError(SynergyError, ValueError):
    """A model file is corrupt, of another version, or not a synergy-lab file."""


class SynthesisError(SynergyError, ValueError):
    """Bad arguments to the online generator."""


class ConfigError(SynergyError, ValueError):
    """A TOML configuration is invalid. The message names the file and the key."""


class OutputError(SynergyError, OSError):
    """An output could not be written, or was written wrong; the message names the path."""


class SynergyWarning(UserWarning):
    """Something a user should know that does not stop the command (the CLI shows it as one
    ``synergy: warning: ...`` line)."""


class MissingExtraError(SynergyError, ImportError):
    """An optional dependency (an extra) is not installed."""


def require(module: str, extra: str, purpose: str):
    """Import an optional module or raise a clear :class:`MissingExtraError`.

    Parameters
    ----------
    module : str
        Module to import, e.g. ``"pyrender"``.
    extra : str
        Name of the synergy-lab extra that provides it, e.g. ``"render"``.
    purpose : str
        What it is needed for, shown in the message.
    """
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError as err:
        raise MissingExtraError(
            f"{purpose} needs the optional package '{module}' ({err}). "
            f"Install it with: pip install 'synergy-lab[{extra}]'"
        ) from err
