"""User-facing errors: the message names the file, field or flag and says the fix."""

from __future__ import annotations


class HcrmpError(Exception):
    """An error caused by user input or the environment, not by a bug in hcrmp-data.

    The CLI prints its message as one line on stderr and exits non-zero, without a traceback.
    """


class ConfigError(HcrmpError):
    """A configuration value is missing, unknown or invalid."""


class SimulationError(HcrmpError):
    """SUMO failed to start or to step, or a network file is broken."""
