"""Exceptions whose messages are meant for users (shown without a traceback)."""


class MotionSynthError(Exception):
    """Base class: a problem the user can fix (bad file, bad config, bad argument)."""


class MotionDataError(MotionSynthError):
    """Motion data that cannot be read or used; the message names the file and the problem."""


class CheckpointError(MotionSynthError):
    """A checkpoint that is missing, truncated, tampered with or incompatible."""


class ConfigError(MotionSynthError):
    """A configuration file or ``--set`` override that is invalid."""
