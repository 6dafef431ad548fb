"""Exception types of the core library."""


class CraftError(Exception):
    """Base class of every error raised by craft_ros."""


class ConfigError(CraftError, ValueError):
    """A configuration value is invalid (bad parameter, unknown object, ...)."""


class SceneError(CraftError):
    """A scene could not be sampled or built."""
