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

import dataclasses
from collections.abc import Sequence
from typing import Any

import numpy as np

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
from .tracking import TrackingController, TrackingParams, neutral_inertia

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
    "torque_unit_gains",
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


def torque_unit_gains(
    nominal: ReducedDynamics, effort_limit: Sequence[float | None] | None = None
) -> dict[str, dict[str, tuple[tuple[str, float], ...]]]:
    """Every built-in controller's default gains that turn a velocity error into a
    generalized force, resolved on ``nominal``'s robot with the actuators' effort limits
    ``effort_limit`` (one per actuator, ``robot.tau_names``; None: unlimited), as
    ``{controller: {gain: ((coordinate, value), ...)}}`` [N s/m, N m s/rad; K_Z per unit of
    ``|Z| + Z_M``].

    BSC's ``K4`` (v, omega) and ``K_b`` (arm joints) and NN's ``K4`` and ``K_Z`` are
    resolved per coordinate from the nominal inertia and capped by the effort limits
    (:func:`~.tracking.torque_gains`). CTC, QP, SMNN and HSMNN write their laws in
    acceleration units times the nominal ``Mbar0(q)``: their gains (CTC's and QP's ``K4``,
    HSMNN's ``k_v``, SMNN's and HSMNN's switching bound ``psi_max``) are listed as
    ``Mbar_ii`` times the gain, the torque gain (or bound, N m) at the neutral
    configuration.
    """
    robot = nominal.robot
    eta, arms = robot.eta_names, robot.arm_joints
    inertia = neutral_inertia(nominal)
    out: dict[str, dict[str, tuple[tuple[str, float], ...]]] = {}

    def pairs(names: Sequence[str], values: Any) -> tuple[tuple[str, float], ...]:
        vals = np.broadcast_to(np.asarray(values, dtype=float), (len(names),))
        return tuple((str(k), float(v)) for k, v in zip(names, vals.tolist()))

    for name, (cls, params_cls) in CONTROLLERS.items():
        fields = {f.name for f in dataclasses.fields(params_cls)}
        given = {"effort_limit": effort_limit} if "effort_limit" in fields else {}
        params: Any = params_cls.from_mapping(given).resolved(nominal)
        table: dict[str, tuple[tuple[str, float], ...]] = {}
        if name == "bsc":
            table["K4"] = pairs(eta[:2], params.K4)
            if arms:
                table["K_b"] = pairs(arms, params.K_b)
        elif name == "nn":
            table["K4"] = pairs(eta, params.K4)
            table["K_Z"] = pairs(eta, params.K_Z)
        elif name in ("ctc", "qp"):  # both write K4 as an acceleration rate
            table["Mbar_ii K4"] = pairs(eta, inertia * np.asarray(params.K4))
        elif name in ("smnn", "hsmnn"):
            controller: Any = cls(nominal, params, path="numpy")
            if name == "hsmnn":
                table["Mbar_ii k_v"] = pairs(eta, inertia * np.asarray(params.k_v))
            table["Mbar_ii psi_max"] = pairs(eta, inertia * controller.psi_max)
        if table:  # qp: a whole-body QP over accelerations, no velocity-error gain
            out[name] = table
    return out


def controller_name(text: str) -> str:
    """The registered name of ``text`` in any case (``HSMNN`` -> ``hsmnn``, as README
    writes them); ``text`` unchanged when no registered name matches it, so the caller's
    error names what was written."""
    if text in CONTROLLERS:
        return text
    lower = {name.lower(): name for name in CONTROLLERS}
    return lower.get(text.lower(), text)
