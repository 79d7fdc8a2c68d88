"""The robot model: the strict URDF checks (``urdf_check``), the confinement of every file
a robot pulls in (``resources``), the Pinocchio robot with its planar root, wheels, arms
and locked joints (``robot``, ``robots_erd``) and the reduced dynamics A, S, B and Mbar
(``dynamics``). It may import the top-level leaves (``errors``, ``_ranges``, ``limits``,
``outputs``) and ``kernels``, nothing else of mmctrl.
"""
