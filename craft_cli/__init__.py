"""The `craft` command: the one place that imports every layer."""
