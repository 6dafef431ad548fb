"""What `craft bag view` and `craft export view` show, as viewer-neutral records (pure: the
Rerun calls live in craft_cli.viewers)."""
