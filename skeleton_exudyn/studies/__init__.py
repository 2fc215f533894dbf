"""The studies layer: what simulates many descents, between the run layer and analysis.

The sweep runner on Dask (``sweep``, driving ``sweep_file``, ``sweep_worker``,
``sweep_cluster``, ``sweep_store``, ``sweep_progress``), uncertainty bands (``band``, ranked by
``sensitivity``), calibration to timing data (``calibration_file``, ``calibrate``), the line
optimizer (``optimize``), the backend benchmark (``bench``), a scene on both backends
(``backends``) and section practice's reference run (``reference_run``). Only the commands
import it, and analysis for reading a study's results (modules that never reach the run loop).
"""
