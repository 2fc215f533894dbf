"""The model layer: the one sled model both solvers call (thesis chapter 3).

Euler-parameter kinematics (``kinematics``), the rigid body's mass matrix and quadratic
velocity terms (``rigidbody``); the compiled model in modules of one concern each: the slot
layouts of its flat arrays and the named views of its work buffer (``layout``, the contract
the solvers' compiled code reads), the scalar laws (``laws``), the surface query and packed
surface arrays (``surface_access``), contact kinematics (``contact``), forces, power and
energy (``forces``) and the compiled entry points (``entry_points``); ``SledModel`` with its
compiled interface (``sled``) and the initial state of a run (``start``). Imports only
``core`` (and the track builder's surface kernels).
"""
