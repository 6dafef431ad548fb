"""Subcommands of `craft`."""
