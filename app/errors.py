"""The error hierarchy that ``cli.py`` maps to one clear line and an exit code.

Every error a user can cause (a bad job file, an unreadable video, a wrong weights file, a database in the
wrong state) is one of these; anything else is a bug and keeps its traceback.
"""


class TrafficJobError(Exception):
    """Base of every error traffic-job reports to the user as one line."""

    exit_code = 2


class ConfigError(TrafficJobError):
    """A job file, camera file or command-line value is wrong. The message names the file and the field."""


class VideoError(TrafficJobError):
    """A video cannot be opened or decoded. Fails that video alone, not the run."""

    exit_code = 1


class WeightsError(TrafficJobError):
    """A weights file is missing, truncated, unsafe or of the wrong architecture."""


class DatabaseError(TrafficJobError):
    """The database cannot be opened, is locked by another run, or has an unexpected schema."""


class ClusterError(TrafficJobError):
    """The cluster running the videos was lost mid-run. The run stops; the next run resumes from the shards."""

    exit_code = 1


class InputFormatError(TrafficJobError):
    """A detections, tracks or annotation file has a malformed line (the message names file and line)."""
