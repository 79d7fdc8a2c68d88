"""Resource limits: every size an input can make mmctrl allocate, checked before allocating.

Each limit below has a default and a documented way to raise it; an input beyond it is
refused with a one-line :class:`~mmctrl.errors.MmctrlError` (exit 2 on the command line)
that names the limit and how to raise it.

=============================  ===========  ==============================================
limit                          default      raise it with
=============================  ===========  ==============================================
joints that move in a URDF     200          ``[robot] max_joints`` (scenario key),
(every type but fixed)                      ``inspect --max-joints``,
                                            ``load_robot(max_joints=...)``
visual and collision elements  1,000        ``[robot] max_geometries``,
in a URDF                                   ``inspect --max-geometries``,
                                            ``load_robot(max_geometries=...)``
bytes of the mesh files a      32 MB        ``[robot] max_mesh_bytes``,
robot load opens (all                       ``load_robot(max_mesh_bytes=...)``
together)
kinematic tree depth (joints   256          ``[robot] max_depth``, ``inspect --max-depth``,
from the root to a leaf)                    ``load_robot(max_depth=...)``; never beyond
                                            :data:`HARD_MAX_DEPTH`
memory of a run's logs         2 GB         ``[limits] memory`` (bytes), e.g.
(all controllers of a run)                  ``--set limits.memory=8e9``;
                                            ``simulate(memory_budget=...)``
RK4 substeps per control tick  1,000        ``[limits] substeps``, e.g.
                                            ``--set limits.substeps=5000``;
                                            ``simulate(max_substeps=...)``
MuJoCo steps per control       1,000        ``[limits] mujoco_steps``, e.g.
period (dt / timestep)                      ``--set limits.mujoco_steps=5000``;
                                            ``MujocoPlant(max_steps=...)``
MuJoCo steps of the settle     100,000      :data:`MAX_SETTLE_STEPS` (Python only)
(settle_time / timestep)
bytes of a TOML file (a        1 MiB        :data:`MAX_TOML_BYTES` (Python only)
scenario, ``--gains``)
nesting of a TOML value        32           :data:`MAX_TOML_DEPTH` (Python only)
wait for a Dask scheduler's    5 s          :data:`SCHEDULER_TIMEOUT`,
connect and handshake                       ``dask_client(timeout=...)``
hidden neurons of a network    10,000       :data:`MAX_HIDDEN` (Python only)
actuator and sensor latency    10,000       :data:`MAX_LATENCY` (Python only)
(control periods)
sweep samples                  1,000,000    :data:`MAX_SAMPLES` (Python only)
tuning trials (``--trials``,   10,000       :data:`MAX_TRIALS` (Python only)
the rows of a ``study.db``)
training samples of a tuning   10,000       :data:`MAX_TRAIN` (Python only)
(``--train``)
trajectory file (waypoints)    100,000 rows :data:`MAX_TRAJECTORY_ROWS`,
                               and 16 MB    :data:`MAX_TRAJECTORY_BYTES` (Python only)
=============================  ===========  ==============================================

Why these numbers: Pinocchio's model data takes about 64 nv^3 bytes (nv: the coordinates
of the joints that move, fixed joints are merged away): 0.54 GB for 200 joints, 1.04 GB
for 254 (an ``inspect`` of a 254-joint chain took 1.2 GB and 30 s, 400 joints 4.4 GB),
and its URDF parser recurses once per tree level (a 4,000-level chain overflows its
stack). Its geometry build grows faster than the square of the shapes (1,000 boxes
1.7 s, 5,000 boxes 120 s). A mesh costs about 20 bytes of memory per byte of binary STL
once Pinocchio has built its collision structure (a 50 MB STL took 1.25 GB); only the
visual meshes of a drawing robot and a wheel's meshes when its radius comes from them
are opened (:mod:`mmctrl.model.robot`). A run
keeps every logged row in memory (:func:`estimate_log_bytes`). The replay and live frame
rate (``--fps``) must be a finite number > 0 and at most the control rate ``1/dt``
(:func:`check_fps`: the command line refuses a faster rate, a replay of saved logs
lowers it).
"""

from __future__ import annotations

import math
import os
import stat
import sys
from typing import Any

from .errors import MmctrlError, ParameterError, clip, shown

__all__ = [
    "HARD_MAX_DEPTH",
    "MAX_DEPTH",
    "MAX_GEOMETRIES",
    "MAX_HIDDEN",
    "MAX_JOINTS",
    "MAX_LATENCY",
    "MAX_MESH_BYTES",
    "MAX_SAMPLES",
    "MAX_TRAIN",
    "MAX_TRIALS",
    "MAX_MUJOCO_STEPS",
    "MAX_SETTLE_STEPS",
    "MAX_TRAJECTORY_BYTES",
    "MAX_TRAJECTORY_ROWS",
    "MAX_SUBSTEPS",
    "MAX_TOML_BYTES",
    "MAX_TOML_DEPTH",
    "MEMORY_BUDGET",
    "SCHEDULER_TIMEOUT",
    "check_fps",
    "check_mujoco_steps",
    "check_run_size",
    "check_toml_value",
    "load_user_toml",
    "read_user_text",
    "estimate_log_bytes",
    "format_bytes",
]

MAX_JOINTS = 200
"""Default largest number of ``<joint>`` elements that move (every type but ``fixed``) in
a URDF."""

MAX_GEOMETRIES = 1000
"""Default largest number of ``<visual>`` and ``<collision>`` elements in a URDF."""

MAX_MESH_BYTES = 32_000_000
"""Default largest total size [bytes] of the mesh files one robot load opens."""

MAX_DEPTH = 256
"""Default largest depth of the kinematic tree (joints on the longest root-to-leaf path)."""

HARD_MAX_DEPTH = 1000
"""Largest tree depth accepted at all: Pinocchio's URDF parser recurses once per level
(a 2,000-level chain loads, a 4,000-level one crashes the process)."""

MEMORY_BUDGET = 2_000_000_000
"""Default budget of a run's logs in memory [bytes] (2 GB), all controllers together."""

MAX_SUBSTEPS = 1000
"""Default largest number of RK4 substeps per control period."""

MAX_MUJOCO_STEPS = 1000
"""Default largest number of MuJoCo steps per control period (``dt / timestep``)."""

MAX_SETTLE_STEPS = 100_000
"""Largest number of MuJoCo steps of the settle before t = 0 (``settle_time / timestep``)."""

MAX_TOML_BYTES = 1 << 20
"""Largest TOML file a user hands in (a scenario, ``--gains``, a ``best.toml``) [bytes],
1 MiB: the shipped scenarios take a few kB."""

MAX_TOML_DEPTH = 32
"""Deepest nesting of tables and arrays in a TOML file or ``--set`` value: a scenario's
deepest key is 4 levels; Python's TOML parser recurses once per level."""

MAX_HIDDEN = 10_000
"""Largest number of hidden neurons of a controller's network (``hidden``)."""

MAX_SAMPLES = 1_000_000
"""Largest number of samples of one sweep (also of ``mmctrl tune --test``, a sweep)."""

MAX_TRIALS = 10_000
"""Largest number of trials of a tuning: ``--trials`` and the rows of the ``trials`` table
of a ``study.db`` it resumes, counted before Optuna loads them (Optuna holds every trial in
memory: a 100,000-trial study took about 1 GB and a minute to load)."""

MAX_TRAIN = 10_000
"""Largest number of training samples of a tuning (``--train``): every trial runs each."""

MAX_LATENCY = 10_000

#: rows of a trajectory file (``[reference.base] file``), checked before it is parsed
MAX_TRAJECTORY_ROWS = 100_000
#: bytes of a trajectory file, checked before it is read
MAX_TRAJECTORY_BYTES = 16 * 2**20
"""Largest actuator or sensor latency [control periods]: each sizes a FIFO of that many
torques or readings (``[plant.actuators] latency``, ``[plant.sensors] latency``)."""

SCHEDULER_TIMEOUT = 5.0
"""Longest wait [s] for a Dask scheduler (``--scheduler``) to accept a connection and
complete Dask's handshake; a closed port, a silent listener or a peer that does not speak
Dask is refused after it."""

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
        raise ParameterError(f"{what} must be a number > 0 [1/s], got {shown(fps)}") from None
    if not math.isfinite(value) or value <= 0:
        raise ParameterError(f"{what} must be a finite number > 0 [1/s], got {shown(fps)}")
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
    keyword arguments of :func:`~mmctrl.sim.simulate.simulate`.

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


def check_mujoco_steps(
    *,
    dt: float,
    timestep: float,
    settle_time: float,
    max_steps: int | None = None,
    where: str = "",
    how: str = "plant",
) -> int:
    """The MuJoCo steps of one control period, ``round(dt / timestep)``, checked before any
    is taken: at most ``max_steps`` (default :data:`MAX_MUJOCO_STEPS`), and the settle's
    ``settle_time / timestep`` at most :data:`MAX_SETTLE_STEPS`; ParameterError (one line,
    naming the key, the steps and the limit and how to raise it) otherwise. A count too
    large to represent (``1e-3 / 1e-300``) is refused the same way.

    ``dt`` [s]: the control period; ``timestep`` and ``settle_time`` [s]: ``[plant.mujoco]``;
    ``where`` begins the messages; ``how``: ``"scenario"`` names the scenario key that
    raises the limit, otherwise the keyword of :class:`~mmctrl.plants.mujoco.MujocoPlant`.
    """
    cap = MAX_MUJOCO_STEPS if max_steps is None else int(max_steps)
    prefix = f"{where}: " if where else ""
    ratio = dt / timestep
    if not ratio <= cap + 0.5:  # also inf and nan
        steps = f"{ratio:.0f}" if ratio < 1e15 else f"{ratio:.3g}"
        steps = steps if math.isfinite(ratio) else "unboundedly many"
        want = f"{math.ceil(ratio)}" if ratio < 1e15 else "STEPS"
        raise_with = (
            f"--set limits.mujoco_steps={want} ([limits] mujoco_steps)"
            if how == "scenario"
            else f"max_steps={want}"
        )
        raise ParameterError(
            f"{prefix}plant.mujoco.timestep {timestep:g} s gives {steps} MuJoCo steps per "
            f"control period (dt = {dt:g} s), over the limit of {cap}; raise the timestep, "
            f"or raise the limit with {raise_with}"
        )
    settle = settle_time / timestep
    if not settle <= MAX_SETTLE_STEPS + 0.5:
        raise ParameterError(
            f"{prefix}plant.mujoco.settle_time {settle_time:g} s at timestep {timestep:g} s "
            f"is {settle:.3g} MuJoCo steps, over the limit of {MAX_SETTLE_STEPS} "
            "(mmctrl.limits.MAX_SETTLE_STEPS); raise the timestep or shorten settle_time"
        )
    return int(round(ratio))


def read_user_text(
    path: str | os.PathLike[str],
    what: str,
    *,
    limit: int = MAX_TOML_BYTES,
    error: type[MmctrlError] = ParameterError,
) -> str:
    """The text of a file the user hands in, read as UTF-8 (a BOM dropped), at most
    ``limit`` bytes: the one reader of every such TOML file (scenario, ``--gains``,
    ``best.toml``). Only a regular file is read: a FIFO, a socket or a device (``/dev/zero``)
    is refused without reading (opened non-blocking, checked with ``fstat``), and a file
    over ``limit`` after at most ``limit + 1`` bytes.

    ``path``: the file; ``what`` begins every message (``--gains best.toml``); ``error``:
    the MmctrlError subclass raised, with one line naming the problem.
    """
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0)
    try:
        fd = os.open(os.fspath(path), flags)
    except OSError as exc:  # "cannot read (No such file or directory)"
        raise error(f"{what}: cannot read ({exc.strerror or type(exc).__name__})") from None
    try:
        info = os.fstat(fd)
        if stat.S_ISDIR(info.st_mode):
            raise error(f"{what}: is a folder, not a file")
        if not stat.S_ISREG(info.st_mode):
            raise error(f"{what}: not a regular file (a device, FIFO or socket); not read")
        over = f"over the limit of {limit} bytes (mmctrl.limits.MAX_TOML_BYTES)"
        if info.st_size > limit:
            raise error(f"{what}: the file is {info.st_size} bytes, {over}")
        chunks: list[bytes] = []
        size = 0
        while size <= limit:  # a file growing while read stops at limit + 1 bytes
            chunk = os.read(fd, min(1 << 20, limit + 1 - size))
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
        if size > limit:
            raise error(f"{what}: the file is {over}")
    except OSError as exc:
        raise error(f"{what}: cannot read ({exc.strerror or type(exc).__name__})") from None
    finally:
        os.close(fd)
    try:
        return b"".join(chunks).decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise error(f"{what}: not UTF-8 (invalid byte at offset {exc.start})") from None


def check_toml_value(
    value: Any, what: str, error: type[MmctrlError] = ParameterError, depth: int = MAX_TOML_DEPTH
) -> None:
    """Refuse a parsed TOML value nested deeper than ``depth`` tables and arrays or holding
    an integer beyond 64 bits (TOML's integers are 64-bit; Python's parser does not check),
    one line naming the key; walked without recursion.

    ``value``: the parsed table or value; ``what`` begins the messages; ``error``: the
    MmctrlError subclass raised.
    """
    stack: list[tuple[Any, str, int]] = [(value, "", 0)]
    while stack:
        node, key, level = stack.pop()
        where = f"{what}: {clip(key)}" if key else what
        if isinstance(node, (dict, list)):
            if level >= depth:
                raise error(
                    f"{where}: nested deeper than {depth} tables and arrays "
                    "(mmctrl.limits.MAX_TOML_DEPTH)"
                )
            items = node.items() if isinstance(node, dict) else enumerate(node)
            for k, v in items:
                stack.append((v, f"{key}.{k}" if key else str(k), level + 1))
        elif isinstance(node, int) and not isinstance(node, bool) and not -(2**63) <= node < 2**63:
            raise error(
                f"{where}: the integer {shown(node, 40)} does not fit in 64 bits "
                "(TOML integers are 64-bit)"
            )


def load_user_toml(
    path: str | os.PathLike[str],
    what: str,
    *,
    error: type[MmctrlError] = ParameterError,
    invalid: str = "not valid TOML",
) -> dict[str, Any]:
    """A TOML file the user hands in, read by :func:`read_user_text` (bounded, regular
    files only), parsed, and checked by :func:`check_toml_value` (nesting, 64-bit
    integers); every problem one line, as ``error``.

    ``path``: the file; ``what`` begins the messages; ``invalid``: the words of a parse
    error (``"not valid TOML"``).
    """
    if sys.version_info >= (3, 11):
        import tomllib
    else:  # pragma: no cover
        import tomli as tomllib

    text = read_user_text(path, what, error=error)
    try:
        table = tomllib.loads(text)
    except (tomllib.TOMLDecodeError, ValueError) as exc:  # ValueError: a 5,000-digit integer
        raise error(f"{what}: {invalid} ({clip(' '.join(str(exc).split()))})") from None
    except RecursionError:
        raise error(
            f"{what}: nested deeper than {MAX_TOML_DEPTH} tables and arrays "
            "(mmctrl.limits.MAX_TOML_DEPTH)"
        ) from None
    check_toml_value(table, what, error)
    return table
