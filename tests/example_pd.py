"""A velocity-error PD controller with a fast tick: the example of CONTRIBUTING.md.

``tau = Bbar^-1 (K e_s)`` with ``e_s = V_cd - eta`` from the shared kinematic step. Its tick
is :func:`pd_tick` (a plain-Python loop on the declared buffers); :data:`FAMILY` compiles it
with the shared ticks, or runs it interpreted; :meth:`PD._control` is its numpy
specification. ``tests/test_kernels.py`` compiles it, runs it on every path and compares.
"""

from __future__ import annotations

import dataclasses
import sys
from typing import Any

import numpy as np

from mmctrl.controllers import TrackingController, TrackingParams
from mmctrl.controllers._params import gain
from mmctrl.kernels import ticks
from mmctrl.kernels.family import Family
from mmctrl.kernels.layout import Layout, Segments
from mmctrl.kernels.sparse import matvec
from mmctrl.kernels.ticks import common as tick
from mmctrl.kernels.ticks.common import kinematics

# 1. the declaration: the tick's entry point and its own segments (here one scratch
# vector at W_TMP); its header slot holds the scratch's offset within W_TMP
SPEC = tick.Spec("pd_tick", scratch=Segments(("K_es", "n")))
(T_KES,) = SPEC.scratch_slots.values()


# 2. the loop: plain Python on the buffers, explicit loops, sums left to right
def pd_tick(
    ip: np.ndarray,
    w: np.ndarray,
    dt: float,
    coords: np.ndarray,
    eta: np.ndarray,
    ref: np.ndarray,
    out: np.ndarray,
) -> int:
    """``out = (tau, e, z1, e_s, V_cd, V_cd_dot, V_kin, lyapunov)``; a status."""
    status = kinematics(ip, w, dt, coords, eta, ref, out)  # e ... V_cd_dot and V_kin into out
    if status != tick.OK:
        return status
    n = ip[tick.N]  # the common slots through the module: numba reads them as constants
    oes = ip[tick.O_ES]  # e_s in out (its offset, from the declared output layout)
    gv, tmp = ip[tick.W_GV], ip[tick.W_TMP] + ip[T_KES]
    ss = 0.0
    for i in range(n):
        es = out[oes + i]
        w[tmp + i] = w[gv + i] * es
        ss += es * es
    matvec(w, ip[tick.W_BINV], n, w, tmp, out, 0)  # tau = Bbar^-1 (K e_s)
    of = ip[tick.O_F]  # the scalars (common.SCALARS: V_kin, lyapunov)
    out[of + tick.F_LYAP] = out[of + tick.F_VKIN] + 0.5 * ss
    return tick.OK


# 3. register: the family of the shared tick modules and this one
FAMILY = Family((*ticks.MODULES, sys.modules[__name__]), SPEC.entries, ticks.WRITTEN)


@dataclasses.dataclass(frozen=True, kw_only=True)
class PDParams(TrackingParams):
    """``K`` [1/s]: velocity-error gain, scalar or one per reduced coordinate."""

    K: float | tuple[float, ...] = gain(10.0)


# 4. the controller: name, params and tick declared once; TrackingController lays out the
# declared segments and its _run_tick calls pd_tick (no inputs besides the common ones)
class PD(TrackingController, name="pd", params=PDParams, tick=SPEC):
    params: PDParams
    tick_family = FAMILY

    def _setup(self) -> None:
        self.K = self._vector("K", self.n, self.eta_description)

    # its own entries of the common header (tick.TICK): the gains
    def _layout(self, lay: Layout) -> None:
        lay.floats(tick.W_GV, self.K)

    # the numpy specification the tick is tested against
    def _control(
        self, dt: Any, state: Any, ref: Any, kin: Any
    ) -> tuple[Any, dict[str, Any], float]:
        tau = self.Bbar_inv @ (self.K * kin.e_s)
        return tau, {}, float(kin.lyapunov) + 0.5 * float(kin.e_s @ kin.e_s)
