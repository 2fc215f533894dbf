"""What runs many simulations on top of the run layer: the line optimizer (``optimize``), the
backend benchmark (``bench``), a scene on both backends (``backends``) and section practice's
reference run (``reference_run``)."""
