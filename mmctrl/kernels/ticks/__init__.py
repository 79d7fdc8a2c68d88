"""The controllers' ticks, one module per law family, compiled or interpreted together.

:mod:`.common` holds what every tick shares (the kinematic step, the layout :data:`TICK`,
the status codes); :mod:`.ctc`, :mod:`.bsc`, :mod:`.nn` and :mod:`.smnn` one law family
each. :data:`FAMILY` (:class:`mmctrl.kernels.family.Family`) runs their entry points
compiled by numba or interpreted by CPython, bit for bit the same. A new tick is a new
module here, added to :data:`MODULES` and its entry points to :data:`ENTRIES`
(CONTRIBUTING.md, "A controller's fast tick").
"""

from __future__ import annotations

from .. import sparse
from ..family import Family
from . import bsc, common, ctc, nn, smnn

__all__ = ["ENTRIES", "FAMILY", "MODULES", "WRITTEN"]

#: every module of the family (the sparse kernels they call first)
MODULES = (sparse, common, ctc, bsc, nn, smnn)
#: the ticks' entry points
ENTRIES = ("ctc_accel", "ctc_torque", "bsc_kinematics", "bsc_torque", "nn_tick", "smnn_tick")
#: the 1-D arguments a tick writes (copied back on the interpreted path)
WRITTEN = ("ip", "w", "v", "a", "out")

FAMILY = Family(MODULES, ENTRIES, WRITTEN)
