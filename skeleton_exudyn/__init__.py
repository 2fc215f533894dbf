"""Skeleton sled simulator: Exudyn sled physics, reference solver, scenes, play, logs, reports."""

__version__ = "0.1.0"
