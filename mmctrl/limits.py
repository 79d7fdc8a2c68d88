"""Resource limits: every size an input can make mmctrl allocate, checked before allocating.

Each limit below has a default and a documented way to raise it; an input beyond it is
refused with a one-line :class:`~mmctrl.errors.MmctrlError` (exit 2 on the command line)
that names the limit and how to raise it.

=============================  ===========  ==============================================
limit                          default      raise it with
=============================  ===========  ==============================================
joints in a URDF               256          ``[robot] max_joints`` (scenario key),
                                            ``inspect --max-joints``,
                                            ``load_robot(max_joints=...)``
kinematic tree depth (joints   256          ``[robot] max_depth``, ``inspect --max-depth``,
from the root to a leaf)                    ``load_robot(max_depth=...)``; never beyond
                                            :data:`HARD_MAX_DEPTH`
memory of a run's logs         2 GB         ``[limits] memory`` (bytes), e.g.
(all controllers of a run)                  ``--set limits.memory=8e9``;
                                            ``simulate(memory_budget=...)``
RK4 substeps per control tick  1,000        ``[limits] substeps``, e.g.
                                            ``--set limits.substeps=5000``;
                                            ``simulate(max_substeps=...)``
hidden neurons of a network    10,000       :data:`MAX_HIDDEN` (Python only)
actuator and sensor latency    10,000       :data:`MAX_LATENCY` (Python only)
(control periods)
sweep samples                  1,000,000    :data:`MAX_SAMPLES` (Python only)
trajectory file (waypoints)    100,000 rows :data:`MAX_TRAJECTORY_ROWS`,
                               and 16 MB    :data:`MAX_TRAJECTORY_BYTES` (Python only)
=============================  ===========  ==============================================

Why these numbers: Pinocchio's memory grows with the cube of the number of joints (an
``inspect`` of a 256-joint robot takes about 1.3 GB, 400 joints 4.4 GB), and its URDF
parser recurses once per tree level (a 4,000-level chain overflows its stack). A run
keeps every logged row in memory (:func:`estimate_log_bytes`). The replay and live frame
rate (``--fps``) must be a finite number > 0 and at most the control rate ``1/dt``
(:func:`check_fps`: the command line refuses a faster rate, a replay of saved logs
lowers it).
"""

from __future__ import annotations

import math

from .errors import ParameterError

__all__ = [
    "HARD_MAX_DEPTH",
    "MAX_DEPTH",
    "MAX_HIDDEN",
    "MAX_JOINTS",
    "MAX_LATENCY",
    "MAX_SAMPLES",
    "MAX_TRAJECTORY_BYTES",
    "MAX_TRAJECTORY_ROWS",
    "MAX_SUBSTEPS",
    "MEMORY_BUDGET",
    "check_fps",
    "check_run_size",
    "estimate_log_bytes",
    "format_bytes",
]

MAX_JOINTS = 256
"""Default largest number of ``<joint>`` elements in a URDF."""

MAX_DEPTH = 256
"""Default largest depth of the kinematic tree (joints on the longest root-to-leaf path)."""

HARD_MAX_DEPTH = 1000
"""Largest tree depth accepted at all: Pinocchio's URDF parser recurses once per level
(a 2,000-level chain loads, a 4,000-level one crashes the process)."""

MEMORY_BUDGET = 2_000_000_000
"""Default budget of a run's logs in memory [bytes] (2 GB), all controllers together."""

MAX_SUBSTEPS = 1000
"""Default largest number of RK4 substeps per control period."""

MAX_HIDDEN = 10_000
"""Largest number of hidden neurons of a controller's network (``hidden``)."""

MAX_SAMPLES = 1_000_000
"""Largest number of samples of one sweep."""

MAX_LATENCY = 10_000

#: rows of a trajectory file (``[reference.base] file``), checked before it is parsed
MAX_TRAJECTORY_ROWS = 100_000
#: bytes of a trajectory file, checked before it is read
MAX_TRAJECTORY_BYTES = 16 * 2**20
"""Largest actuator or sensor latency [control periods]: each sizes a FIFO of that many
torques or readings (``[plant.actuators] latency``, ``[plant.sensors] latency``)."""

_FLOAT = 8  # bytes per logged number (float64)


def format_bytes(value: float) -> str:
    """``2.1 GB`` style text of a byte count.

    ``value``: a number of bytes.
    """
    for unit, size in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if abs(value) >= size:
            return f"{value / size:.3g} {unit}"
    return f"{value:.0f} B"


def check_fps(
    fps: float, dt: float | None = None, what: str = "--fps", refuse: bool = False
) -> float:
    """A replay or live frame rate [1/s]: a finite number > 0, at most the control rate
    ``1/dt`` when ``dt`` is given (a log holds no more frames than that): a faster rate
    is refused when ``refuse`` (the command line, before running), else lowered to it.

    ``fps`` is the rate to check; ``what`` names it in errors (``--fps``).
    """
    try:
        value = float(fps)
    except (TypeError, ValueError):
        raise ParameterError(f"{what} must be a number > 0 [1/s], got {fps!r}") from None
    if not math.isfinite(value) or value <= 0:
        raise ParameterError(f"{what} must be a finite number > 0 [1/s], got {fps!r}")
    if dt is not None and math.isfinite(dt) and dt > 0 and value > 1.0 / dt:
        if refuse:
            raise ParameterError(
                f"{what} {value:g} is over the control rate 1/dt = {1.0 / dt:g} frames/s "
                f"(dt = {dt:g} s), the most a log holds; give at most {1.0 / dt:g}"
            )
        value = 1.0 / dt
    return value


def estimate_log_bytes(
    rows: float,
    nv: int,
    n: int,
    n_arm: int,
    signals: int | None = None,
    actuated: bool = False,
    buffers: int = 0,
) -> float:
    """Bytes the simulator holds for a log of ``rows`` rows (a float; never overflows).

    One row: ``t`` (1), ``coords`` (nv), ``eta`` and ``tau`` (2 n), the reference pose
    and velocity (5), ``q_d`` and ``dq_d`` (2 n_arm), the reference table read on the
    control grid (7 + 2 n_arm) and the controller's signals (``signals`` floats per row;
    ``6 n + 8`` when not known, more than the built-in controllers log); with
    ``actuated`` (actuators in the loop) also the commanded torque ``tau_cmd`` (n).
    ``buffers``: floats held once per run, whatever its length (the actuators' and
    sensors' latency FIFOs and the sensors' block of normals).
    """
    extra = (6 * n + 8 if signals is None else signals) + (n if actuated else 0)
    per_row = 1 + nv + 2 * n + 5 + 2 * n_arm + 7 + 2 * n_arm + extra
    return (float(rows) * per_row + float(buffers)) * _FLOAT


def check_run_size(
    *,
    duration: float,
    dt: float,
    substeps: int,
    nv: int,
    n: int,
    n_arm: int,
    controllers: int = 1,
    signals: int | None = None,
    memory_budget: float | None = None,
    max_substeps: int | None = None,
    where: str = "",
    how: str = "budget",
    actuated: bool = False,
    buffers: int = 0,
) -> int:
    """Check a run's size before anything is allocated; return the number of log rows.

    Raises :class:`~mmctrl.errors.ParameterError` (one line, naming the limit and how to
    raise it) when ``substeps`` exceeds ``max_substeps`` or the logs of ``controllers``
    runs (:func:`estimate_log_bytes`) exceed ``memory_budget``. ``how`` is the text that
    says how to raise a limit: ``"scenario"`` names the scenario keys, otherwise the
    keyword arguments of :func:`~mmctrl.simulate.simulate`.

    The run: ``duration`` and ``dt`` [s], ``substeps`` per period, ``nv`` velocity
    coordinates, ``n`` reduced coordinates, ``n_arm`` arm joints, ``signals`` logged signal
    columns (default: an estimate), ``actuated``: actuators in the loop (the log also holds
    ``tau_cmd``), ``buffers``: floats held once per run (:func:`estimate_log_bytes`);
    ``where`` begins the error messages.
    """
    budget = MEMORY_BUDGET if memory_budget is None else float(memory_budget)
    cap = MAX_SUBSTEPS if max_substeps is None else int(max_substeps)
    prefix = f"{where}: " if where else ""
    scenario = how == "scenario"
    if substeps > cap:
        raise_with = (
            f"--set limits.substeps={substeps} ([limits] substeps)"
            if scenario
            else f"max_substeps={substeps}"
        )
        raise ParameterError(
            f"{prefix}substeps {substeps} is over the limit of {cap} RK4 steps per control "
            f"period; lower it, or raise the limit with {raise_with}"
        )
    ratio = duration / dt  # may be inf for 1e300 / 1e-12
    rows = ratio + 1.0 if math.isfinite(ratio) else math.inf
    need = estimate_log_bytes(rows, nv, n, n_arm, signals, actuated, buffers) * max(1, controllers)
    if not need <= budget:
        runs = f" ({controllers} controllers)" if controllers > 1 else ""
        size = f"{rows:.3g} rows" if math.isfinite(rows) else "an unbounded number of rows"
        want = f"{need:.3g}" if need <= 1e12 else "BYTES"
        raise_with = (
            f"--set limits.memory={want} ([limits] memory, in bytes)"
            if scenario
            else f"memory_budget={want}"
        )
        raise ParameterError(
            f"{prefix}the logs of duration {duration:g} s at dt = {dt:g} s would take "
            f"{format_bytes(need) if math.isfinite(need) else 'unbounded memory'}{runs} "
            f"({size}), over the memory budget of {format_bytes(budget)}; shorten the "
            f"duration, raise dt, or raise the budget with {raise_with}"
        )
    return int(round(ratio))
