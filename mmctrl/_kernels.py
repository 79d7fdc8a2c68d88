"""The compiled (numba) kernels of the fast path: the plant's and the controllers'.

This module imports numba. :mod:`mmctrl.dynamics` imports it lazily (see
:func:`mmctrl.dynamics.accelerator`) and falls back to the reference path when the import
fails, when ``MMCTRL_PURE_PYTHON=1`` is set or when ``fast=False`` is asked for; nothing
else imports it, so ``import mmctrl`` never pays numba's import time.

The kernels are not written here: :func:`compile_family` compiles plain-Python modules
that also run uncompiled as their own, bit-identical reference: the plant's reduced model
and RK4 stages (:mod:`mmctrl._stepper`, exposed below under the same names, with its
:class:`~mmctrl._stepper.Pack` and status codes) and the controllers' ticks
(:mod:`mmctrl.controllers._tick`).
"""

from __future__ import annotations

import types
from collections.abc import Sequence
from typing import Any

from numba import njit

from . import _stepper
from ._stepper import (
    NONFINITE_MATRIX,
    NONFINITE_RHS,
    OK,
    STATE_BEYOND_BOUNDS,
    STATE_NONFINITE,
    Pack,
)

__all__ = [
    "NONFINITE_MATRIX",
    "NONFINITE_RHS",
    "OK",
    "STATE_BEYOND_BOUNDS",
    "STATE_NONFINITE",
    "Pack",
    "compile_family",
    "configure",
    "forward",
    "lift",
    "prepare",
    "project",
    "record",
    "reduce_full",
    "reduce_upper",
    "rk4_first",
    "rk4_stage",
    "tau_ok",
]

_FAMILIES: dict[str, types.SimpleNamespace] = {}


def compile_family(module: types.ModuleType, names: Sequence[str]) -> types.SimpleNamespace:
    """Compiled copies of the plain-Python functions ``names`` of ``module``, by name.

    For code that must also run uncompiled, as its own reference (:mod:`mmctrl._stepper`,
    :mod:`mmctrl.controllers._tick`): each function is copied with a private copy of the
    module's globals in which every name of the family is bound to its compiled copy, so
    compiled code calls compiled code while ``module`` itself stays plain Python. The copies
    are compiled with ``cache=True``, ``error_model="numpy"`` and no fastmath, lazily at
    their first call. Memoised per module.
    """
    key = module.__name__
    family = _FAMILIES.get(key)
    if family is None:
        namespace: dict[str, Any] = dict(vars(module))
        compiled: dict[str, Any] = {}
        for name in names:
            fn = getattr(module, name)
            clone = types.FunctionType(
                fn.__code__, namespace, fn.__name__, fn.__defaults__, fn.__closure__
            )
            clone.__qualname__ = fn.__qualname__
            clone.__module__ = fn.__module__
            clone.__doc__ = fn.__doc__
            compiled[name] = namespace[name] = njit(cache=True, error_model="numpy")(clone)
        family = _FAMILIES[key] = types.SimpleNamespace(**compiled)
    return family


_plant = compile_family(_stepper, _stepper.KERNELS)
configure = _plant.configure
lift = _plant.lift
project = _plant.project
reduce_upper = _plant.reduce_upper
reduce_full = _plant.reduce_full
prepare = _plant.prepare
forward = _plant.forward
rk4_stage = _plant.rk4_stage
rk4_first = _plant.rk4_first
record = _plant.record
tau_ok = _plant.tau_ok
