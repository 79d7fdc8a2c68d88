"""Torque-level tracking controllers on the nominal reduced model.

Each controller combines a kinematic law (:mod:`~mmctrl.controllers.kinematic`:
Kanayama or the paper's eq. 9 for the base, eq. 10 for the arms) with a torque law:

========  ===========================  =====================================
name      class, parameters            law
========  ===========================  =====================================
``ctc``   :class:`CTC`, CTCParams       computed torque on the nominal model
``bsc``   :class:`BSC`, BSCParams       model-based backstepping, eqs. (11)-(12)
``nn``    :class:`NN`, NNParams         Fierro & Lewis (1998) two-layer NN
``smnn``  :class:`SMNN`, SMNNParams     sliding-mode RBF network, eq. (21)
``hsmnn`` :class:`HSMNN`, HSMNNParams   hybrid SMNN, eq. (22), laws (29)-(31)
``qp``    :class:`QP`, QPParams         whole-body QP with every limit inside the law
========  ===========================  =====================================

:func:`make_controller` builds one by name from plain parameter values (a scenario
file's ``[controllers.<name>]`` table).

Each tick runs compiled (numba) code on preallocated buffers by default
(``path="compiled"``); ``path="interpreted"`` (the default with ``MMCTRL_PURE_PYTHON=1``
or without numba) runs the same code uncompiled, with bit-identical results, and
``path="numpy"`` the plain numpy formulas of each ``_control``, the specification (see
:mod:`~mmctrl.controllers.tracking` and :mod:`mmctrl.kernels.ticks`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from ..errors import ParameterError, did_you_mean
from ..model.dynamics import ReducedDynamics
from ..signals.ee import EETask
from .base import Controller, ControlOutput, Measurement
from .bsc import BSC, BSCParams
from .ctc import CTC, CTCParams
from .hsmnn import HSMNN, HSMNNParams
from .kinematic import KanayamaGains, KinematicLaw, TsaiGains
from .nn import NN, NNParams
from .qp import QP, QPParams
from .smnn import SMNN, SMNNParams
from .tracking import TrackingController, TrackingParams

__all__ = [
    "BSC",
    "CONTROLLERS",
    "CTC",
    "HSMNN",
    "NN",
    "QP",
    "SMNN",
    "BSCParams",
    "CTCParams",
    "ControlOutput",
    "Controller",
    "HSMNNParams",
    "KanayamaGains",
    "KinematicLaw",
    "Measurement",
    "NNParams",
    "QPParams",
    "SMNNParams",
    "TrackingController",
    "TrackingParams",
    "TsaiGains",
    "controller_name",
    "make_controller",
]

#: name -> (controller class, parameter class)
CONTROLLERS: dict[str, tuple[type[TrackingController], type[TrackingParams]]] = {
    "ctc": (CTC, CTCParams),
    "bsc": (BSC, BSCParams),
    "nn": (NN, NNParams),
    "smnn": (SMNN, SMNNParams),
    "hsmnn": (HSMNN, HSMNNParams),
    "qp": (QP, QPParams),
}


def make_controller(
    name: str,
    nominal: ReducedDynamics,
    *,
    path: str | None = None,
    ee_tasks: Sequence[EETask] = (),
    **params: Any,
) -> TrackingController:
    """The controller ``name`` on the nominal model, with parameters from plain values.

    Unknown controller or parameter names raise ParameterError listing the known ones;
    values out of range raise ParameterError, sizes that do not fit the robot
    DimensionError. ``path``: ``"compiled"``, ``"interpreted"`` or ``"numpy"`` (see
    :class:`TrackingController`; ``None``: the default).

    ``ee_tasks``: end-effector tasks (:class:`~mmctrl.signals.ee.EETask`) for a controller
    that takes them (``takes_ee_tasks``: ``qp``); ParameterError for one that does not.

    ``params``: the parameters' fields as keywords (plain values or nested tables), e.g.
    ``k_v=5`` or ``kinematic_gains={"k_x": 2}``.
    """
    if name not in CONTROLLERS:
        raise ParameterError(
            f"unknown controller {name!r}; known: {', '.join(CONTROLLERS)}"
            f"{did_you_mean(name, CONTROLLERS)}"
        )
    cls, params_cls = CONTROLLERS[name]
    if getattr(cls, "takes_ee_tasks", False):
        return cls(nominal, params_cls.from_mapping(params), path=path, ee_tasks=ee_tasks)
    if ee_tasks:
        raise ParameterError(f"controller {name!r} takes no end-effector tasks")
    return cls(nominal, params_cls.from_mapping(params), path=path)


def controller_name(text: str) -> str:
    """The registered name of ``text`` in any case (``HSMNN`` -> ``hsmnn``, as README
    writes them); ``text`` unchanged when no registered name matches it, so the caller's
    error names what was written."""
    if text in CONTROLLERS:
        return text
    lower = {name.lower(): name for name in CONTROLLERS}
    return lower.get(text.lower(), text)
