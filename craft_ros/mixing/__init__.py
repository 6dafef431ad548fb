"""Offline mixing: episode bags to trajectories, stage segmentation, action labels, D_mix, cache."""
