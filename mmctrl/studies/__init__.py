"""Scenarios and the studies made of them: the scenario as validated data (``scenario``),
the one step that turns it into a run's parts (``assembly``), runs of a scenario with
their files (``experiment``), one-parameter studies (``parameter``), Monte Carlo sweeps
(``sweep``), Optuna tuning (``tune``) and the fair study (``fair``). It may import every
stage below it, ``reports`` and ``viz`` included; only ``cli`` and the package's top-
level API sit above it.
"""
