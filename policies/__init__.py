"""Policies: torch behaviour cloning on the SRP/PIP mixture (imports the core, never nodes)."""
