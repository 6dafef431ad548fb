"""Exports of episode bags into the dataset formats training stacks read."""
