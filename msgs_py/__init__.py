"""The topic contract of craft-ros and helpers to build and read its messages."""
