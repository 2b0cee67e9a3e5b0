"""The cell's model: what the simulator, the real backend and the planner share, without pybullet.

Robot descriptions (``robots``: URDF and SRDF text, TCP frames, closing axes), their kinematics
(``kinematics``), the clips' geometry and the seat check (``clips``), the ViTac gel's pose, pixel
grid and sensor model (``gel``), and a cable's state as centrelines (``cable``). Everything here
is plain numpy; dlo.sim builds its bodies from it, dlo.planning its scene, dlo.real its frames.
No module here imports dlo.sim, dlo.planning, dlo.control or dlo.real (tests/test_layers.py).
"""
