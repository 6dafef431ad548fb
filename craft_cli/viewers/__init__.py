"""Viewer back-ends of `craft bag view` and `craft export view` (Rerun): the only modules
importing a viewer SDK, turning craft_ros.viewing records into its calls."""
