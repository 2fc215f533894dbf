"""The run layer: from a scene file to a run log.

Scenes (``scene``: TOML, validated before anything runs), the one track loader, the run
wiring and session shared by ``skeleton run`` and play (``session``), the run log's format,
writer and reader (``runlog``), the software versions recorded (``versions``), the figures
of a run result (``results``) and the local run history (``history``). Many runs at once
(sweeps, bands, calibration, the benchmark) are the studies layer's.
"""
