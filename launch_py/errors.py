"""Exception type of the launcher."""

from craft_ros.errors import CraftError


class LaunchError(CraftError):
    """A graph could not be described, configured or started."""
