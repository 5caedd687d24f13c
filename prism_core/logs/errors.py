"""The one error a robot-log reader raises: the file cannot become a trajectory, and why."""

from prism_core.errors import InputError


class LogFormatError(InputError):
    """A robot log (MCAP) was rejected: not MCAP, truncated, unusable, or its data is invalid."""
