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
    """A physics computation cannot run or failed: bad input in physics terms
    (``speed_rad_s: must be > 0``), no convergence, an inconsistent state.

    ``parameter`` names the physics argument at fault (None if none): a
    command line maps it to its own option (``--speed``)."""

    def __init__(self, message: str, parameter: str | None = None):
        super().__init__(message)
        self.parameter = parameter

    def for_option(self, options: dict[str, str]) -> "SolverError":
        """The same error worded with a command-line option: ``{parameter: '--flag'}``."""
        flag = options.get(self.parameter or "")
        text = str(self)
        if flag is None:
            return self
        if text.startswith(f"{self.parameter}:"):
            text = text[len(self.parameter) + 1:].lstrip()
        return SolverError(f"{flag}: {text}", parameter=self.parameter)
