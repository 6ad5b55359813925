"""Exception hierarchy: one root class, specific subclasses.

Every message names the offending key, file or value so that the command line
can print it as a single line (exit status 2) instead of a traceback.
"""


class ChatterMonitorError(Exception):
    """Root of every error raised on purpose by chatter_monitor."""


class ConfigError(ChatterMonitorError, ValueError):
    """A configuration value is missing, misspelt, of the wrong type or out of range."""


class LayupError(ConfigError):
    """A laminate layup string cannot be parsed."""


class MapFileError(ChatterMonitorError):
    """A stability-map file is missing, corrupt or of an unknown version."""


class BagError(ChatterMonitorError):
    """A bag directory or MCAP file is missing, corrupt or lacks expected topics."""


class SolverError(ChatterMonitorError):
    """A numerical procedure failed to converge or met an inconsistent state."""
