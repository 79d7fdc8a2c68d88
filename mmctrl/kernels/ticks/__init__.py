"""The controllers' ticks, one module per law family, compiled or interpreted together.

:mod:`.common` holds what every tick shares (the kinematic step, the layout :data:`TICK`,
the status codes); :mod:`.ctc`, :mod:`.bsc`, :mod:`.nn`, :mod:`.smnn` and :mod:`.qp` one law family
each. :data:`FAMILY` (:class:`mmctrl.kernels.family.Family`) runs their entry points
compiled by numba or interpreted by CPython, bit for bit the same. A new tick is a new
module here that declares a :class:`~.common.Spec`, added to :data:`LAWS`, from which
:data:`ENTRIES` gathers its entry points (CONTRIBUTING.md, "A controller's fast tick").
"""

from __future__ import annotations

from .. import sparse
from ..family import Family
from . import bsc, common, ctc, nn, qp, smnn

__all__ = ["ENTRIES", "FAMILY", "LAWS", "MODULES", "WRITTEN"]

#: the law families' tick modules
LAWS = (ctc, bsc, nn, smnn, qp)
#: every module of the family (the sparse kernels they call first)
MODULES = (sparse, common, *LAWS)
#: the ticks' entry points (each module declares its own in its ``SPEC``)
ENTRIES = tuple(name for module in LAWS for name in module.SPEC.entries)
#: the 1-D arguments a tick writes (copied back on the interpreted path)
WRITTEN = ("ip", "w", "v", "a", "out")

FAMILY = Family(MODULES, ENTRIES, WRITTEN)
