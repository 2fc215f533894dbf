"""The studies layer: what simulates many descents, between the run layer and analysis.

The sweep runner on Dask (``sweep``, driving ``sweep_file``, ``sweep_worker``,
``sweep_cluster``, ``sweep_store``, ``sweep_progress``), uncertainty bands (``band``, ranked by
``sensitivity``), calibration to timing data (``calibration_file``, ``calibrate``) and the line
optimizer (``optimize``). Only the commands import it, and analysis for reading a study's
results (modules that never reach the run loop).
"""
