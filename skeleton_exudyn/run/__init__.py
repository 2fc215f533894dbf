"""The run layer: from a scene file to a run log.

Scenes (``scene``: TOML, validated before anything runs), the one track loader, the run
wiring and session shared by ``skeleton run`` and play (``session``), the run log's format,
writer and reader (``runlog``), the software versions recorded (``versions``), the figures
of a run result (``results``), sweeps on Dask (``sweep``) and the local run history
(``history``).
"""
