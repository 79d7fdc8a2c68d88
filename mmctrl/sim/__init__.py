"""The closed loop and its scores: ``simulate`` runs a controller against a plant and
records the log, ``metrics`` scores a log. It may import every stage below it: the top-
level leaves, ``kernels``, ``model``, ``signals``, ``controllers`` and ``plants``.
"""
