"""Exception types of the core library."""

from enum import IntEnum


class CraftError(Exception):
    """Base class of every error raised by craft_ros."""


class ConfigError(CraftError, ValueError):
    """A configuration value is invalid (bad parameter, unknown object, ...)."""


class SceneError(CraftError):
    """A scene could not be sampled or built."""


class NodeExit(IntEnum):
    """How a node process exits: what the launcher and the pools read from its code."""

    OK = 0
    ERROR = 1  # any other CraftError, or a crash
    CONFIG = 2  # bad parameters: nothing ran
    FATAL = 3  # FatalNodeError: no restart can fix it (e.g. the recorder cannot write)
    ORPHANED = 4  # the launcher died and the node did not stop on SIGINT in time
    STALLED = 5  # StalledNodeError: another node stopped answering; restart the graph
    INTERRUPTED = 130  # stopped by SIGINT
