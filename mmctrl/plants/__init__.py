"""The true plants the simulator drives (the ``Plant`` protocol, docs/plants.md):
``reduced`` (the perturbed reduced model, ``TruePlant``), ``mujoco`` (MuJoCo contact
physics from the same URDF; ``mujoco`` is imported inside it only) and the plant's
actuator and sensor models (``actuators``, ``sensors``). It may import the top-level
leaves, ``kernels``, ``model`` and ``signals``; never a controller
(``tests/test_layering.py``: controllers and plants are siblings).
"""
