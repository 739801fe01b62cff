"""Exceptions: one root, children that also inherit the matching built-in."""


class HydrahilError(Exception):
    """Root of every error hydrahil raises on purpose; the CLI prints it as ``error:``."""


class ConfigError(HydrahilError, ValueError):
    """A parameter, option or scenario value is out of range or unknown."""


class DbcError(HydrahilError, ValueError):
    """A DBC file is missing, does not parse, or breaks the CAN-matrix contract."""


class EdsError(HydrahilError, ValueError):
    """An EDS file is missing, does not import, or lacks what its device must have."""


class OutputError(HydrahilError, OSError):
    """A file the command writes (a figure, a table) could not be written."""


class BusError(HydrahilError, OSError):
    """A python-can bus could not be opened or failed while in use."""


class UnitError(HydrahilError, ValueError):
    """A DBC unit not in :data:`hydrahil.matrix.units.UNITS`, or two units of different quantities."""


class NonFiniteSignal(HydrahilError, ValueError):
    """A physical value to be sent is NaN or infinite."""


class PlantDiverged(HydrahilError, ArithmeticError):
    """The plant state became NaN or infinite."""


class Unsupported(HydrahilError):
    """A message the precompiled codec (:mod:`hydrahil.matrix.compiled_codec`) does not handle; the
    codec then takes the cantools path, so it never reaches a user."""


class Unencodable(HydrahilError):
    """cantools cannot encode a rest-bus message's start values (the text says why)."""


class HookFailed(ConfigError):
    """A rest-bus checksum hook raised or returned no whole number (the text says which)."""
