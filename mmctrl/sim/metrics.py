"""Tracking metrics of a simulation log (pure functions of the log).

* position error vector ``p_e = (e1, e2, e3, z_1 ... z_k)``: the platform's Kanayama error
  ``T_e (q_r - q)`` (e3 wrapped to (-pi, pi]) and every arm joint error ``q_i - q_id``;
* velocity error ``e_s = V_cd - eta`` as the controller reports it (signal ``e_s``); a
  log without it (open loop) falls back to the error against the reference velocities;
* ``sse_position = int |p_e|^2 dt``, ``sse_velocity = int |e_s|^2 dt``,
  ``effort = int sum_i |tau_i| dt``. The SSEs are integrated by the trapezoidal rule over
  the logged ticks; the effort exactly, as ``sum_k sum_i |tau_i,k| dt`` over the applied
  (zero-order-hold) inputs; ``final_position_error = |p_e(t_end)|``.

The alternative readings of the SSEs (:data:`READINGS`; the paper does not say which it
uses, and verdicts can flip between them):

* ``sse_velocity_ref = int |e_r|^2 dt`` with ``e_r = (v_r, w_r, dq_d) - eta``, the error
  against the *reference* velocities (the reference's ``(v_r, w_r)`` and the arms'
  ``dq_d``) instead of the controller's ``V_cd`` (:func:`reference_velocity_error`);
* ``sse_position_base = int |(e1, e2, e3)|^2 dt``, the platform's Kanayama error alone,
  without the arm joints (equal to ``sse_position`` on a base without arms);
* ``sse_total = sse_position + sse_velocity`` (the float sum of the two).

Actuator metrics (docs/model.md section 8.1), of the applied rows (all but the last):
``peak_tau_cmd`` and ``peak_tau`` [N m, or N for a prismatic joint], the largest
``|tau_cmd_i|`` (the controller's command) and ``|tau_i|`` (applied) over every actuator,
and ``saturation``, per actuator
(``meta["tau_names"]``) the fraction of the time its applied torque was at its effort
limit (``meta["effort_limits"]``; ``None`` for an actuator without one, every actuator of
a run without actuators in the loop). Like the scored metrics they are ``None`` unless the
run finished.

Range metrics, of a log whose ``meta["joint_ranges"]`` gives the arm joints' URDF ranges
(``{joint: (coords index, lower, upper)}``; :data:`RANGE_METRICS`, ``None`` without it):
``range_violation`` [rad or m], the worst excursion of a joint beyond its range over the
run (0 inside), ``range_joint`` the joint where it happened (``""`` when none left its
range), and ``at_stop``, the fraction of the logged ticks with some joint at or beyond a
bound (within :data:`AT_STOP` of it). They are computed on a partial log too.

Validity metrics (docs/plants.md), of a log that holds the validity signals of a contact
plant (the MuJoCo plant; :data:`VALIDITY_METRICS`, absent for the reduced plant, whatever
the run's status): ``max_slip`` [m/s], the largest slip speed of a driving wheel;
``liftoff_time``, the fraction of the logged ticks with a driving wheel off the ground;
``max_tilt`` [rad], the largest ``|roll|`` or ``|pitch|`` of the base.

End-effector metrics, of a run of a scenario with end-effector tasks (``[reference.ee]``;
:func:`ee_metrics`, :data:`EE_METRICS`, of the signals :func:`record_ee` adds to the log):
the frame's position by forward kinematics of the logged coordinates on the robot's
model, its error ``e_ee = |p(t) - p_ref(t)|`` [m] against the task's reference, from the
task's settle time on:
``ee_sse_position = int e_ee^2 dt`` (trapezoidal, over the logged ticks from the settle
time), ``ee_final_position_error = e_ee(t_end)``, ``ee_max_position_error = max e_ee``;
per task under ``ee`` (task name -> those three), and the worst over the tasks under the
same names at the top level. Scored metrics: ``None`` unless the run finished.

QP metrics, of a log of the ``qp`` controller (its signal ``qp_relaxed``, the number of
constraint groups a tick relaxed, and ``qp_active``, the groups with a row at its bound as
bits of :data:`QP_GROUPS`; :data:`QP_METRICS`, absent for the other controllers):
``qp_relaxed_ticks``, how many logged ticks relaxed some constraint (0 when the QP was
feasible throughout); ``qp_bound_time``, per group (effort, traction, speed, range, zmp)
the fraction of the logged ticks a row of it was at its bound (0 for a group the
controller does not have). Computed on a partial log too.

Every run also carries ``status`` (``"ok"``, ``"diverged"``, ``"tipped"`` (the base of a
contact plant tipped over); ``"interrupted"`` for a run a
Ctrl-C stopped, see :func:`not_run`), ``t_end`` (the last logged time [s]) and ``cause`` (why
a run did not finish: the divergence message, ``""`` if ok). A run that did not finish is
scored on a truncated log, which is not comparable with a finished run (a run that diverged
at t = 0 has SSE 0): its scored metrics (:data:`SCORED`) are ``None``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..controllers.kinematic import wrap_angle
from ..controllers.qp import CONSTRAINTS
from ..signals.log import SimulationLog

__all__ = [
    "ACTUATOR_METRICS",
    "EE_METRICS",
    "ee_metrics",
    "ee_signal",
    "record_ee",
    "AT_STOP",
    "RANGE_METRICS",
    "RANGE_TOLERANCE",
    "SATURATED",
    "QP_GROUPS",
    "QP_METRICS",
    "range_metrics",
    "qp_metrics",
    "PRIMARY",
    "READINGS",
    "SCORED",
    "VALIDITY_METRICS",
    "cumulative",
    "metrics",
    "not_run",
    "position_error",
    "reference_velocity_error",
    "saturation",
    "saturation_peak",
    "status_notes",
    "status_text",
    "velocity_error",
    "wrap_angle",
]


def platform_error(log: SimulationLog) -> np.ndarray:
    """``(e1, e2, e3)`` per tick: ``T_e(theta) (q_r - q)`` in the robot frame (N+1, 3)."""
    x, y, th = log.coords[:, 0], log.coords[:, 1], log.coords[:, 2]
    dx = log.ref_pose[:, 0] - x
    dy = log.ref_pose[:, 1] - y
    c, s = np.cos(th), np.sin(th)
    return np.column_stack([c * dx + s * dy, -s * dx + c * dy, wrap_angle(log.ref_pose[:, 2] - th)])


def arm_error(log: SimulationLog) -> np.ndarray:
    """``z_1 = q - q_d`` for every arm joint, eta order (N+1, n_arm)."""
    names = list(log.meta["coordinate_names"])
    cols = [names.index(joint) for joint in log.meta["eta_names"][2:]]
    return np.asarray(log.coords[:, cols] - log.q_d)


def position_error(log: SimulationLog) -> np.ndarray:
    """The overall position error vector (N+1, 3 + n_arm) of the run's ``log``."""
    return np.column_stack([platform_error(log), arm_error(log)])


def velocity_error(log: SimulationLog) -> np.ndarray:
    """``e_s = V_cd - eta`` (N+1, n) of the run's ``log``."""
    if "e_s" in log.signals:
        return np.asarray(log.signals["e_s"])
    return reference_velocity_error(log)


def reference_velocity_error(log: SimulationLog) -> np.ndarray:
    """``(v_r, w_r, dq_d) - eta`` (N+1, n): the velocity error of the run's ``log`` against
    the reference velocities (not the controller's ``V_cd``)."""
    ref = np.column_stack([log.ref_velocity, log.dq_d])
    return np.asarray(ref - log.eta)


def cumulative(log: SimulationLog, values: np.ndarray) -> np.ndarray:
    """Running time integral (trapezoidal) of a per-tick series, starting at 0.

    ``values`` (N+1, ...): the series on the time grid ``log.t`` of the run's ``log``.
    """
    values = np.asarray(values, dtype=float)
    steps = np.diff(log.t).reshape((-1,) + (1,) * (values.ndim - 1))
    areas = np.cumsum(steps * (values[1:] + values[:-1]) / 2.0, axis=0)
    return np.concatenate([np.zeros((1,) + values.shape[1:]), areas], axis=0)


def _trapezoid(values: np.ndarray, t: np.ndarray) -> float:
    return float(np.trapezoid(values, t)) if len(t) > 1 else 0.0


def effort_rate(log: SimulationLog) -> np.ndarray:
    """``sum_i |tau_i|`` per tick [N m]."""
    return np.asarray(np.sum(np.abs(log.tau), axis=1))


#: the actuator metrics (module docstring); ``None`` unless its status is ``"ok"``
ACTUATOR_METRICS = ("peak_tau_cmd", "peak_tau", "saturation")

#: the alternative readings of the SSEs (module docstring), after the four primary metrics
READINGS = ("sse_velocity_ref", "sse_position_base", "sse_total")

#: the four primary metrics (the paper's SSEs as mmctrl reads them, effort, final error)
PRIMARY = ("sse_position", "sse_velocity", "effort", "final_position_error")

#: the metrics that score a run; ``None`` unless its status is ``"ok"``
SCORED = (*PRIMARY, *READINGS)


#: the validity metrics (module docstring): in the metrics of a log with validity signals
VALIDITY_METRICS = ("max_slip", "liftoff_time", "max_tilt")


def _cause(message: str) -> str:
    """The cause in a message ``"diverged at t = 0.012 s: <cause>"`` (or ``"tipped at ..."``)."""
    head, sep, tail = str(message).partition(" s: ")
    stopped = head.startswith(("diverged at t", "tipped at t"))
    return tail.strip() if sep and stopped else str(message).strip()


def validity_metrics(log: SimulationLog) -> dict[str, float]:
    """:data:`VALIDITY_METRICS` of ``log`` from its validity signals (``{}`` without them:
    a run on the reduced plant)."""
    signals = log.signals
    if "lift_off" not in signals:
        return {}

    def peak(*names: str) -> float:
        values = np.abs(np.column_stack([signals[name] for name in names]))
        return float(np.nanmax(values, initial=0.0))

    lifted = np.asarray(signals["lift_off"])
    lifted = lifted[np.isfinite(lifted)]
    return {
        "max_slip": peak("slip_right", "slip_left"),
        "liftoff_time": float(np.mean(lifted > 0.5)) if lifted.size else 0.0,
        "max_tilt": peak("roll", "pitch"),
    }


#: the QP metrics (module docstring): in the metrics of a ``qp`` run's log
QP_METRICS = ("qp_relaxed_ticks", "qp_bound_time")
#: the qp controller's constraint groups, in the order of the bits of its ``qp_active``
#: signal
QP_GROUPS: tuple[str, ...] = CONSTRAINTS


def qp_metrics(log: SimulationLog) -> dict[str, Any]:
    """:data:`QP_METRICS` of ``log`` from the ``qp`` controller's ``qp_relaxed`` and
    ``qp_active`` signals (``{}`` without them: another controller)."""
    relaxed = log.signals.get("qp_relaxed")
    if relaxed is None:
        return {}
    values = np.asarray(relaxed, dtype=float)
    out: dict[str, Any] = {
        "qp_relaxed_ticks": int(np.count_nonzero(values[np.isfinite(values)] > 0))
    }
    active = log.signals.get("qp_active")
    if active is not None:
        bits = np.asarray(active, dtype=float)
        bits = bits[np.isfinite(bits)].astype(np.int64)
        ticks = max(len(bits), 1)
        out["qp_bound_time"] = {
            name: float(np.count_nonzero(bits & (1 << k))) / ticks
            for k, name in enumerate(QP_GROUPS)
        }
    return out


def saturation(log: SimulationLog) -> dict[str, float | None]:
    """Actuator name -> the fraction of the applied rows of ``log`` (all but the last) its
    applied torque was at its effort limit (``None``: no limit, or no actuators in the loop)."""
    names = list(log.meta.get("tau_names", range(log.tau.shape[1])))
    limits = log.meta.get("effort_limits") or [None] * len(names)
    applied = log.tau[:-1] if len(log.t) > 1 else log.tau
    out: dict[str, float | None] = {}
    for i, (name, limit) in enumerate(zip(names, limits)):
        if limit is None or not applied.shape[0]:
            out[str(name)] = None
            continue
        at = np.abs(applied[:, i]) >= float(limit) * (1.0 - 1e-12)
        out[str(name)] = float(np.count_nonzero(at)) / applied.shape[0]
    return out


def saturation_peak(fractions: dict[str, float | None] | None) -> tuple[float | None, str]:
    """The largest saturation fraction of a run and its actuator, for tables.

    ``fractions``: the ``saturation`` metric (actuator -> fraction or None). Returns
    ``(None, "")`` when no actuator has an effort limit (or the run did not finish); of
    actuators tied at the largest fraction, the first in tau order is named.
    """
    best: tuple[float | None, str] = (None, "")
    for name, value in (fractions or {}).items():
        if value is not None and (best[0] is None or value > best[0]):
            best = (float(value), str(name))
    return best


def _peak(values: np.ndarray) -> float:
    rows = values[:-1] if values.shape[0] > 1 else values
    return float(np.max(np.abs(rows), initial=0.0))


#: the range metrics (module docstring)
RANGE_METRICS = ("range_violation", "range_joint", "at_stop")
#: how close to a bound a joint counts as at its stop [rad or m]
AT_STOP = 1e-3


def range_metrics(log: SimulationLog) -> dict[str, Any]:
    """``range_violation``, ``range_joint`` and ``at_stop`` of the run's ``log`` (module
    docstring); ``None`` each when its meta holds no joint ranges."""
    ranges = log.meta.get("joint_ranges")
    if not ranges or not len(log.t):
        return dict.fromkeys(RANGE_METRICS)
    worst, joint = 0.0, ""
    stop = np.zeros(len(log.t), dtype=bool)
    for name, (index, lower, upper) in ranges.items():
        q = log.coords[:, int(index)]
        excursion = float(np.max(np.maximum(lower - q, q - upper), initial=0.0))
        if excursion > worst:
            worst, joint = excursion, str(name)
        stop |= (q <= lower + AT_STOP) | (q >= upper - AT_STOP)
    return {"range_violation": worst, "range_joint": joint, "at_stop": float(np.mean(stop))}


#: a finished run that spent more than this fraction of its time with an actuator at its
#: effort limit, or with a joint at a stop, says so in its status (:func:`status_text`)
SATURATED = 0.5
#: a finished run whose joint left its URDF range by more than this [rad or m] says so
RANGE_TOLERANCE = 0.05
#: a finished run on a contact plant whose driving wheel slipped faster than this [m/s],
#: or was off the ground in more than :data:`LIFTED` of the ticks, says so
SLIPPED = 0.1
LIFTED = 0.05


def status_text(m: Any) -> str:
    """A run's status as its status line, report and claims word it: ``"ok"`` only for a
    run that finished within its joints' ranges and off its limits most of the time, else
    with what it sat at: ``"ok, saturated 83 %"`` (its most saturated actuator's fraction
    of the time, above :data:`SATURATED`), ``"ok, at a stop 60 %"``, ``"ok, out of range
    0.2 (head_pan_joint)"`` (beyond :data:`RANGE_TOLERANCE`); a ``qp`` run held at one of its
    constraint groups' bounds most of the time (``qp_bound_time`` above :data:`SATURATED`;
    its effort bounds are the actuators', which ``saturated`` reports): ``"ok, at its
    traction bound 99 %"``; on a contact plant ``"ok,
    slipped up to 6.3 m/s, a wheel off the ground 72 %"`` (beyond :data:`SLIPPED`,
    :data:`LIFTED`). ``m``: the run's metrics."""
    status = str(m.get("status", "ok"))
    if status != "ok":
        return status
    return ", ".join([status, *status_notes(m)])


def status_notes(m: Any) -> list[str]:
    """What a finished run sat at, as :func:`status_text` words it after ``ok`` (``[]``:
    nothing); a sweep's row of a finished run carries them as its message. ``m``: the
    run's metrics."""
    notes = []
    sat = m.get("saturation")  # per actuator (a run) or the largest fraction (a sweep row)
    values = sat.values() if isinstance(sat, dict) else [sat]
    fractions = [float(v) for v in values if v is not None and v == v]
    if fractions and max(fractions) > SATURATED:
        notes.append(f"saturated {100 * max(fractions):.0f} %")
    if (m.get("at_stop") or 0.0) > SATURATED:
        notes.append(f"at a stop {100 * float(m['at_stop']):.0f} %")
    if (m.get("range_violation") or 0.0) > RANGE_TOLERANCE:
        notes.append(f"out of range {float(m['range_violation']):.3g} ({m.get('range_joint')})")
    bound = m.get("qp_bound_time")  # the qp controller's own limits (effort: saturated)
    held = bound.items() if isinstance(bound, dict) else []
    for group, fraction in held:
        if group != "effort" and fraction is not None and float(fraction) > SATURATED:
            notes.append(f"at its {group} bound {100 * float(fraction):.0f} %")
    if (m.get("max_slip") or 0.0) > SLIPPED:
        notes.append(f"slipped up to {float(m['max_slip']):.2g} m/s")
    if (m.get("liftoff_time") or 0.0) > LIFTED:
        notes.append(f"a wheel off the ground {100 * float(m['liftoff_time']):.0f} %")
    return notes


def metrics(log: SimulationLog) -> dict[str, Any]:
    """The metrics of a run from its ``log`` (see the module docstring)."""
    t = log.t
    t_end = float(t[-1]) if len(t) else 0.0
    status = log.status
    out: dict[str, Any] = dict.fromkeys(SCORED)
    if status == "ok":
        p = position_error(log)
        es = velocity_error(log)
        applied = np.sum(np.abs(log.tau[:-1]), axis=1) * np.diff(t)
        sse_position = _trapezoid(np.sum(p**2, axis=1), t)
        sse_velocity = _trapezoid(np.sum(es**2, axis=1), t)
        out.update(
            sse_position=sse_position,
            sse_velocity=sse_velocity,
            effort=float(np.sum(applied)),
            final_position_error=float(np.sqrt(np.sum(p[-1] ** 2))),
            sse_velocity_ref=_trapezoid(np.sum(reference_velocity_error(log) ** 2, axis=1), t),
            sse_position_base=_trapezoid(np.sum(p[:, :3] ** 2, axis=1), t),
            sse_total=sse_position + sse_velocity,
        )
    out.update(
        peak_tau_cmd=_peak(log.commanded) if status == "ok" else None,
        peak_tau=_peak(log.tau) if status == "ok" else None,
        saturation=saturation(log) if status == "ok" else None,
    )
    out.update(
        duration=t_end,
        status=status,
        t_end=t_end,
        cause="" if status == "ok" else _cause(log.meta.get("message", "")),
    )
    out.update(range_metrics(log))
    out.update(validity_metrics(log))
    out.update(ee_metrics(log))  # {} without end-effector tasks
    out.update(qp_metrics(log))
    return out


#: the end-effector metrics (module docstring), per task and the worst over the tasks
EE_METRICS = ("ee_sse_position", "ee_final_position_error", "ee_max_position_error")


def ee_signal(name: str, what: str) -> str:
    """The log signal of end-effector task ``name``: ``what`` = ``"position"`` (the
    frame's, by forward kinematics) or ``"reference"`` (its target), (N+1, 3) [m]."""
    return f"ee.{name}.{what}"


def record_ee(log: SimulationLog, robot: Any, tasks: Any) -> None:
    """Add to ``log`` its end-effector tasks ``tasks`` (:class:`mmctrl.signals.ee.EETask`)
    on ``robot``: per task the frame's position at every logged tick (forward kinematics of
    the logged coordinates on the robot's model) and the reference's (signals
    :func:`ee_signal`), and ``meta["ee_tasks"]`` (name -> frame, settle [s]); what
    :func:`ee_metrics`, the figures and the replays read. Nothing without tasks."""
    if not tasks:
        return
    import pinocchio as pin

    model = robot.model
    data = model.createData()
    frames = [model.getFrameId(task.frame) for task in tasks]
    positions = np.empty((len(tasks), len(log.t), 3))
    q = np.empty(model.nq)
    for k, coords in enumerate(log.coords):
        pin.framesForwardKinematics(model, data, robot.configuration(coords, out=q))
        for i, frame in enumerate(frames):
            positions[i, k] = data.oMf[frame].translation
    for task, position in zip(tasks, positions):
        log.signals[ee_signal(task.name, "position")] = position
        log.signals[ee_signal(task.name, "reference")] = task.positions(log.t)
    log.meta["ee_tasks"] = {
        task.name: {"frame": task.frame, "settle": float(task.settle)} for task in tasks
    }


def ee_metrics(log: SimulationLog) -> dict[str, Any]:
    """The end-effector metrics of ``log`` (module docstring; the signals of
    :func:`record_ee`): ``{}`` for a log without end-effector tasks."""
    tasks = log.meta.get("ee_tasks")
    if not tasks:
        return {}
    per: dict[str, dict[str, float | None]] = {}
    for name, spec in tasks.items():
        if log.status != "ok":
            per[name] = dict.fromkeys(EE_METRICS)
            continue
        p, ref = (log.signals[ee_signal(name, w)] for w in ("position", "reference"))
        error = np.linalg.norm(p - ref, axis=1)
        after = log.t >= float(spec["settle"])
        if not after.any():
            after[-1] = True  # a run shorter than the settle time: its last tick
        per[name] = {
            "ee_sse_position": _trapezoid(error[after] ** 2, log.t[after]),
            "ee_final_position_error": float(error[-1]),
            "ee_max_position_error": float(np.max(error[after])),
        }
    out: dict[str, Any] = {"ee": per}
    for key in EE_METRICS:
        values = [m[key] for m in per.values()]
        out[key] = None if any(v is None for v in values) else max(values)  # type: ignore[type-var]
    return out


def not_run(status: str = "interrupted", cause: str = "") -> dict[str, Any]:
    """The metrics of a run that produced no log (e.g. stopped by Ctrl-C).

    ``status``: the run's status; ``cause``: why it did not run (default: the status).
    """
    out: dict[str, Any] = dict.fromkeys((*SCORED, *ACTUATOR_METRICS, *RANGE_METRICS))
    out.update(duration=None, status=status, t_end=None, cause=cause or status)
    return out
