"""The runs package's exception."""

from __future__ import annotations

from craft_ros.errors import CraftError


class RunError(CraftError):
    """A run had to stop (a full disk, a node that keeps dying, every worker lost); what was
    finished is kept and --resume continues."""
