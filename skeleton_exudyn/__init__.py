"""Skeleton sled simulator: sled physics on Exudyn, a reference solver, scenes, play, logs, reports."""

__version__ = "0.1.0"
