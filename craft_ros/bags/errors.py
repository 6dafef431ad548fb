"""Exception type of the bag tools."""

from craft_ros.errors import CraftError


class BagError(CraftError):
    """A bag cannot be written, read or trusted; the message names the bag and the reason."""
