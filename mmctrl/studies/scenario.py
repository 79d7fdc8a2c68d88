"""Scenarios: a robot, a reference, an initial state, uncertainty events and controllers.

A scenario is a TOML file (the built-in ones, ``case-a`` and ``case-b``, ship in
``mmctrl/scenarios/``). Every key, with its type, unit, default and allowed range, is in
``docs/scenarios.md`` (the validator's own list is :data:`SCENARIO_KEYS`). In short::

    name = "case-a"            # text
    duration = 20.0            # [s]
    dt = 0.001                 # control period [s]
    substeps = 1               # RK4 steps per control period (optional)
    seed = 0                   # seed of the controllers' random initial weights (optional)

    [robot]
    urdf = "dual-arm"          # a path (relative to this file), bundled or example-robot-data name
    wheels = ["wheel_right_joint", "wheel_left_joint"]   # optional where detectable
    package_dirs = ["../ros_ws/src"]   # optional: folders of package:// meshes (relative
                               # to this file); meshes come only from trusted folders
    radius = 0.15              # optional overrides [m]
    half_track = 0.75
    [robot.arms]               # optional where detectable: arm -> joints in chain order
    right = ["right_arm_joint1", "right_arm_joint2"]
    auto_lock_casters = true   # optional: lock the detected passive casters at 0
    repair_inertia = false     # optional: replace invalid link inertias by the nearest valid
    max_joints = 200           # optional: raise the URDF size limits (see mmctrl.limits)
    max_depth = 256
    max_geometries = 1000
    max_mesh_bytes = 32000000
    [robot.lock]               # optional: joint name or glob pattern -> value [rad or m]
    "caster_*" = 0.0           # (quote patterns; an exact name wins over a pattern)

    [limits]                   # optional: raise a run's resource limits (mmctrl.limits)
    memory = 2e9               # bytes the logs of a run (all controllers) may take
    substeps = 1000            # largest number of RK4 substeps per control period
    mujoco_steps = 1000        # largest number of MuJoCo steps per control period

    [reference.base]
    type = "circle"            # circle: center, radius, speed, phase (optional, rad)
                               # line: start, heading_deg, speed
                               # lemniscate: center, size, period
    [reference.arms.right]     # q_d = offset + amplitude sin(frequency t + phase), per joint
    amplitude = [1.0, 1.0]     # a number applies to every joint of the arm
    frequency = 1.0
    phase = [0.0, 1.5707963]
    offset = 0.0

    [initial]
    pose = [-5.5, -4.5, 20.0]  # x [m], y [m], theta [deg] of P0
    arms = { right = [-1.0, -1.0], left = -1.0 }
    velocity = [0, 0, ...]     # optional initial eta

    [[uncertainty]]            # events on the true plant, any number
    time = 0.5
    link_mass = { base_link = 50.0 }
    link_inertia = { base_link = 15.0 }
    friction = 4.0             # viscous, reduced coordinates (number or list of n)
    disturbance = [-5, 10, 10, 10, 10, 10]

    [plant.actuators]          # optional (docs/model.md section 8); without it limits = "urdf"
    limits = "urdf"            # "urdf" (default) or "none"; effort/velocity override by glob
    effort = { "right_arm_*" = 150.0 }   # [N m]; velocity = {...} [rad/s]
    rate = 5000.0              # slew limit [N m/s]; lag = 0.005 [s]: number or table
    latency = 1                # control periods
    [plant.sensors]            # optional: seed, noise = {pose, arms, eta} (std devs, SI),
    encoder_counts = { wheels = 4096, arms = 65536 }   # counts/rev; latency = 2

    [controllers.hsmnn]        # one table per controller, keys = its parameters
    kinematic = "tsai"

    [report]                   # optional: what the report checks and says
    claims = ["hsmnn.sse_position < bsc.sse_position"]
    notes = ["The SSE claims hold ..."]
    [[report.study]]           # one-parameter studies behind the verdicts
    controller = "hsmnn"
    parameter = "k_v"
    values = [2.0, 5.0, 10.0]

Unknown keys, wrong types and missing values raise :class:`ScenarioError` naming the
key and the file (or the ``--set KEY=VALUE`` that changed it). Every number is checked
against its entry in :data:`NUMERIC_KEYS` (finite, its sign, at most 1e9 in magnitude,
integers are integers); the controllers' tables against their parameter dataclasses.
A :class:`Scenario` keeps the validated table, so a copy with one value changed
(``with_value("controllers.hsmnn.k_v", 5.0)``) is cheap: the sweeps use it.
The copy records what changed (:attr:`Scenario.overrides`), so reports can say which
values differ from the file's (``--set`` and ``--duration`` on the command line).
"""

from __future__ import annotations

import copy
import dataclasses
import json
import math
import os
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .._ranges import (
    ANY,
    CONTACT_RATIO,
    CONTACT_STIFFNESS,
    LENGTH,
    MAX_STEPS,
    NON_NEGATIVE,
    POSITIVE,
    Range,
)
from ..errors import MmctrlError, ScenarioError, clip, did_you_mean, shown
from ..plants.actuators import LATENCY_RANGE, LIMIT_SOURCES
from ..plants.reduced import JOINT_RANGES
from ..plants.sensors import COUNTS_RANGE

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = [
    "BUILTIN_SCENARIOS",
    "EE_SETTLE",
    "Checker",
    "NUMERIC_KEYS",
    "PLANT_ENGINES",
    "SCENARIO_KEYS",
    "Scenario",
    "apply_overrides",
    "builtin_scenario_path",
    "event_limit_notes",
    "keys_under",
    "load_scenario",
    "toml_literal",
]

_HERE = Path(__file__).resolve().parents[1] / "scenarios"


def _builtin() -> dict[str, Path]:
    return {p.stem: p for p in sorted(_HERE.glob("*.toml"))}


BUILTIN_SCENARIOS: tuple[str, ...] = tuple(_builtin())


def builtin_scenario_path(name: str) -> Path:
    """The TOML file of the built-in scenario ``name`` (``case-a``, ...), or a ScenarioError
    listing the built-in names.
    """
    found = _builtin().get(name)
    if found is None:
        raise ScenarioError(
            f"unknown scenario {name!r}: not a file and not a built-in scenario "
            f"({', '.join(_builtin())}){did_you_mean(name, _builtin())}"
        )
    return found


# ------------------------------------------------------------------ schema checking

Number = (int, float)

#: every numeric key of a scenario (``*``: any name or list index) -> (allowed range,
#: shape: ``"scalar"``, ``"vector"`` (a list of numbers), ``"either"`` (a number applies
#: to every entry) or ``"table"`` (a number, or a table of names whose numbers the key's
#: ``.*`` entry checks)). The one table the checks (and the tests) walk.
NUMERIC_KEYS: dict[str, tuple[Range, str]] = {
    "duration": (Range(0.0, None, open_low=True), "scalar"),  # maximum: the run's budget
    "dt": (Range(0.0, None, open_low=True), "scalar"),  # and dt <= duration
    "substeps": (Range(1, None, integer=True), "scalar"),  # maximum: the run's budget
    "seed": (Range(0, None, integer=True), "scalar"),
    "robot.radius": (LENGTH, "scalar"),
    "robot.half_track": (LENGTH, "scalar"),
    "robot.lock.*": (ANY, "scalar"),
    "robot.max_joints": (Range(1, None, integer=True), "scalar"),
    "robot.max_depth": (Range(1, None, integer=True), "scalar"),  # at most HARD_MAX_DEPTH
    "robot.max_geometries": (Range(1, None, integer=True), "scalar"),
    "robot.max_mesh_bytes": (Range(1, None, integer=True), "scalar"),
    "robot.supports.*": (Range(-100.0, 100.0), "vector"),  # [[x, y], ...] [m] of P0's frame
    "robot.contact_stiffness.*": (CONTACT_STIFFNESS, "scalar"),  # relative to the default 1
    "limits.memory": (Range(0.0, None, open_low=True), "scalar"),  # bytes
    "limits.substeps": (Range(1, None, integer=True), "scalar"),
    "limits.mujoco_steps": (Range(1, None, integer=True), "scalar"),
    "reference.ramp": (NON_NEGATIVE, "scalar"),
    "reference.base.center": (ANY, "vector"),
    "reference.base.start": (ANY, "vector"),
    "reference.base.radius": (POSITIVE, "scalar"),
    "reference.base.speed": (POSITIVE, "scalar"),
    "reference.base.phase": (ANY, "scalar"),
    "reference.base.heading_deg": (ANY, "scalar"),
    "reference.base.size": (POSITIVE, "scalar"),
    "reference.base.period": (POSITIVE, "scalar"),
    "reference.arms.*.offset": (ANY, "either"),
    "reference.arms.*.amplitude": (ANY, "either"),
    "reference.arms.*.frequency": (ANY, "either"),
    "reference.arms.*.phase": (ANY, "either"),
    "reference.ee.*.center": (ANY, "vector"),  # [x, y, z] [m]
    "reference.ee.*.radius": (LENGTH, "scalar"),
    "reference.ee.*.speed": (POSITIVE, "scalar"),
    "reference.ee.*.normal": (ANY, "vector"),  # and not zero
    "reference.ee.*.start": (ANY, "vector"),
    "reference.ee.*.end": (ANY, "vector"),  # and not the start
    "reference.ee.*.points.*": (ANY, "vector"),  # [t, x, y, z] rows, t increasing
    "reference.ee.*.settle": (NON_NEGATIVE, "scalar"),
    "initial.pose": (ANY, "vector"),
    "initial.arms.*": (ANY, "either"),
    "initial.velocity": (ANY, "vector"),
    "uncertainty.*.time": (NON_NEGATIVE, "scalar"),
    "uncertainty.*.link_mass.*": (ANY, "scalar"),  # and the link's mass stays >= 0
    "uncertainty.*.link_inertia.*": (NON_NEGATIVE, "scalar"),
    "uncertainty.*.friction": (NON_NEGATIVE, "either"),
    "uncertainty.*.disturbance": (ANY, "either"),
    "plant.actuators.effort.*": (POSITIVE, "scalar"),
    "plant.actuators.velocity.*": (POSITIVE, "scalar"),
    "plant.actuators.rate": (POSITIVE, "table"),
    "plant.actuators.rate.*": (POSITIVE, "scalar"),
    "plant.actuators.lag": (NON_NEGATIVE, "table"),
    "plant.actuators.lag.*": (NON_NEGATIVE, "scalar"),
    "plant.actuators.latency": (LATENCY_RANGE, "scalar"),
    "plant.sensors.seed": (Range(0, None, integer=True), "scalar"),
    "plant.sensors.noise.pose": (NON_NEGATIVE, "vector"),
    "plant.sensors.noise.arms": (NON_NEGATIVE, "either"),
    "plant.sensors.noise.eta": (NON_NEGATIVE, "either"),
    "plant.sensors.encoder_counts.wheels": (COUNTS_RANGE, "scalar"),
    "plant.sensors.encoder_counts.arms": (COUNTS_RANGE, "scalar"),
    "plant.sensors.latency": (LATENCY_RANGE, "scalar"),
    "plant.mujoco.timestep": (Range(0.0, 1.0, open_low=True), "scalar"),  # and dt a multiple
    "plant.mujoco.solref": (POSITIVE, "vector"),
    "plant.mujoco.solimp": (POSITIVE, "vector"),  # and 0 < dmin <= dmax < 1
    "plant.mujoco.tolerance": (Range(0.0, 1.0, open_low=True), "scalar"),
    "plant.mujoco.iterations": (Range(1, 100_000, integer=True), "scalar"),
    "plant.mujoco.noslip_iterations": (Range(0, 100_000, integer=True), "scalar"),
    "plant.mujoco.impratio": (Range(0.0, 1e6, open_low=True), "scalar"),
    "plant.mujoco.wheel_friction": (Range(0.0, 100.0, open_low=True), "scalar"),
    "plant.mujoco.wheel_mass": (Range(0.0, 1000.0), "scalar"),
    "plant.mujoco.settle_time": (Range(0.0, 10.0), "scalar"),
    "plant.mujoco.tip_angle": (Range(0.0, math.pi, open_low=True), "scalar"),
}

#: ``[plant] engine``: the plant the runs simulate (docs/plants.md)
PLANT_ENGINES = ("reduced", "mujoco")


def _pattern_of(key: str) -> str | None:
    """The :data:`NUMERIC_KEYS` pattern a concrete key (``initial.pose[2]``) falls under."""
    parts = key.split("[")[0].split(".")
    for pattern in NUMERIC_KEYS:
        pp = pattern.split(".")
        if len(pp) == len(parts) and all(a in ("*", b) for a, b in zip(pp, parts)):
            return pattern
    return None


def _expand(node: Any, parts: Sequence[str], prefix: str) -> list[tuple[str, Any]]:
    """The concrete ``(key, value)`` pairs under ``node`` matching the pattern ``parts``."""
    if not parts:
        return [(prefix, node)]
    head, rest = parts[0], parts[1:]
    if isinstance(node, Mapping):
        items = list(node.items())
    elif isinstance(node, list) and head == "*":
        items = [(str(i), v) for i, v in enumerate(node)]
    else:
        return []
    out: list[tuple[str, Any]] = []
    for k, v in items:
        if head in ("*", k):
            out += _expand(v, rest, f"{prefix}.{k}" if prefix else str(k))
    return out


def numeric_values(table: Mapping[str, Any]) -> list[tuple[str, Any, Range, str]]:
    """Every numeric value present in ``table``: ``(key, value, range, shape)``."""
    out = []
    for pattern, (rng, shape) in NUMERIC_KEYS.items():
        for key, value in _expand(table, pattern.split("."), ""):
            out.append((key, value, rng, shape))
    return out


def _origin_key(key: str) -> str:
    """``initial.pose[2]`` -> ``initial.pose.2`` (the spelling of ``--set`` keys)."""
    return key.replace("[", ".").replace("]", "")


class Checker:
    """Walks a TOML table, checking keys and types; errors name the key and file.

    ``origins`` maps the dotted keys changed after loading (``--set``) to how they were
    given (``"--set dt=abc"``): an error about such a key names that rather than the file.
    """

    def __init__(self, source: str, origins: Mapping[str, str] | None = None) -> None:
        self.source = source
        self.origins = dict(origins or {})

    def _found(self, key: str) -> dict[str, str]:
        k = _origin_key(key)
        return {
            o: label
            for o, label in self.origins.items()
            if k == o or k.startswith(o + ".") or (k and o.startswith(k + "."))
        }

    def where(self, key: str) -> str:
        """What an error about ``key`` is prefixed with: the file or the ``--set``."""
        found = self._found(key)
        return ", ".join(dict.fromkeys(found.values())) if found else self.source

    def fail(self, key: str, problem: str) -> ScenarioError:
        if list(self._found(key)) == [_origin_key(key)]:  # "--set dt=abc: must be ..."
            return ScenarioError(f"{self.where(key)}: {problem}")
        return ScenarioError(f"{self.where(key)}: {key}: {problem}")

    def table(
        self, value: Any, key: str, allowed: Sequence[str] | None, required: Sequence[str] = ()
    ) -> dict[str, Any]:
        """``value`` as a table; ``allowed``: its keys (``None``: any names)."""
        if not isinstance(value, Mapping):
            raise self.fail(key, f"must be a table, got {type(value).__name__}")
        for k in value:
            if allowed is not None and k not in allowed:
                raise self.fail(
                    f"{key}.{k}" if key else k,
                    f"unknown key; allowed: {', '.join(allowed)}",
                )
        for k in required:
            if k not in value:
                raise self.fail(f"{key}.{k}" if key else k, "missing value")
        return dict(value)

    def number(self, value: Any, key: str, rng: Range | None = None) -> Any:
        """``value`` checked against ``rng`` (default: the key's :data:`NUMERIC_KEYS` entry)."""
        if rng is None:
            pattern = _pattern_of(key)
            rng = NUMERIC_KEYS[pattern][0] if pattern is not None else ANY
        problem = rng.problem(value)
        if problem is not None:
            raise self.fail(key, problem)
        return rng.coerce(value)

    def vector(
        self, value: Any, key: str, size: int | None = None, broadcast: bool = False
    ) -> np.ndarray:
        if broadcast and not isinstance(value, (list, tuple)):
            number = float(self.number(value, key))
            if size is None:
                raise self.fail(key, "a single number needs a known size")
            return np.full(size, number)
        if not isinstance(value, (list, tuple)):
            raise self.fail(key, f"must be a list of numbers, got {shown(value)}")
        out = np.array(
            [float(self.number(v, f"{key}[{i}]")) for i, v in enumerate(value)], dtype=float
        )
        if size is not None and out.size != size:
            raise self.fail(key, f"must have {size} entries, got {out.size}")
        return out

    def text(self, value: Any, key: str, choices: Sequence[str] | None = None) -> str:
        if not isinstance(value, str):
            raise self.fail(key, f"must be text, got {shown(value)}")
        if choices is not None and value not in choices:
            raise self.fail(key, f"must be one of {', '.join(choices)}, got {shown(value)}")
        return value

    def names(self, value: Any, key: str, size: int | None = None) -> list[str]:
        if not isinstance(value, (list, tuple)) or not all(isinstance(v, str) for v in value):
            raise self.fail(key, f"must be a list of names, got {shown(value)}")
        if size is not None and len(value) != size:
            raise self.fail(key, f"must have {size} names, got {len(value)}")
        return list(value)


#: Every key a scenario may hold, by dotted path: ``*`` stands for a name the file chooses
#: (a joint, link, arm or controller), ``[]`` for each table of an array of tables
#: (``[[uncertainty]]``, ``[[report.study]]``). The validator's allowed keys are read from
#: this one table (:func:`keys_under`), and ``docs/scenarios.md`` documents exactly these
#: (``tests/test_docs.py`` fails when the two differ). A new key goes here, in the
#: validator and in the docs page. Controller parameters (``controllers.*.*``) are checked by
#: each controller's parameter dataclass and documented per controller.
SCENARIO_KEYS: tuple[str, ...] = (
    "name",
    "description",
    "duration",
    "dt",
    "substeps",
    "seed",
    "command_filter",
    # [robot]
    "robot",
    "robot.urdf",
    "robot.wheels",
    "robot.radius",
    "robot.half_track",
    "robot.arms",
    "robot.arms.*",
    "robot.lock",
    "robot.lock.*",
    "robot.auto_lock_casters",
    "robot.repair_inertia",
    "robot.max_joints",
    "robot.max_depth",
    "robot.max_geometries",
    "robot.max_mesh_bytes",
    "robot.package_dirs",
    "robot.supports",
    "robot.contact_stiffness",
    "robot.contact_stiffness.*",
    # (further [robot] keys go here, each with its row in docs/scenarios.md)
    # [reference]
    "reference",
    "reference.ramp",
    "reference.base",
    "reference.base.type",
    "reference.base.center",
    "reference.base.radius",
    "reference.base.speed",
    "reference.base.phase",
    "reference.base.start",
    "reference.base.heading_deg",
    "reference.base.size",
    "reference.base.period",
    "reference.base.file",
    "reference.arms",
    "reference.arms.*",
    "reference.arms.*.offset",
    "reference.arms.*.amplitude",
    "reference.arms.*.frequency",
    "reference.arms.*.phase",
    "reference.arms_file",
    "reference.ee",
    "reference.ee.*",
    "reference.ee.*.frame",
    "reference.ee.*.type",
    "reference.ee.*.center",
    "reference.ee.*.radius",
    "reference.ee.*.speed",
    "reference.ee.*.normal",
    "reference.ee.*.start",
    "reference.ee.*.end",
    "reference.ee.*.points",
    "reference.ee.*.file",
    "reference.ee.*.relative_to",
    "reference.ee.*.orientation",
    "reference.ee.*.settle",
    # [initial]
    "initial",
    "initial.pose",
    "initial.arms",
    "initial.arms.*",
    "initial.velocity",
    # [[uncertainty]]
    "uncertainty",
    "uncertainty[].time",
    "uncertainty[].link_mass",
    "uncertainty[].link_mass.*",
    "uncertainty[].link_inertia",
    "uncertainty[].link_inertia.*",
    "uncertainty[].friction",
    "uncertainty[].disturbance",
    # [controllers.NAME]
    "controllers",
    "controllers.*",
    "controllers.*.*",
    # [report]
    "report",
    "report.claims",
    "report.notes",
    "report.study",
    "report.study[].controller",
    "report.study[].parameter",
    "report.study[].values",
    "report.study[].title",
    # [limits]
    "limits",
    "limits.memory",
    "limits.substeps",
    "limits.mujoco_steps",
    # [plant.actuators], [plant.sensors] (mmctrl.plants.actuators, mmctrl.plants.sensors)
    "plant",
    "plant.actuators",
    "plant.actuators.limits",
    "plant.actuators.effort",
    "plant.actuators.effort.*",
    "plant.actuators.velocity",
    "plant.actuators.velocity.*",
    "plant.actuators.rate",
    "plant.actuators.rate.*",
    "plant.actuators.lag",
    "plant.actuators.lag.*",
    "plant.actuators.latency",
    "plant.sensors",
    "plant.sensors.seed",
    "plant.sensors.noise",
    "plant.sensors.noise.pose",
    "plant.sensors.noise.arms",
    "plant.sensors.noise.eta",
    "plant.sensors.encoder_counts",
    "plant.sensors.encoder_counts.wheels",
    "plant.sensors.encoder_counts.arms",
    "plant.sensors.latency",
    # [plant] engine and [plant.mujoco] (mmctrl.plants.mujoco.MujocoSettings)
    "plant.engine",
    "plant.joint_ranges",
    "plant.mujoco",
    "plant.mujoco.timestep",
    "plant.mujoco.integrator",
    "plant.mujoco.cone",
    "plant.mujoco.solref",
    "plant.mujoco.solimp",
    "plant.mujoco.tolerance",
    "plant.mujoco.iterations",
    "plant.mujoco.noslip_iterations",
    "plant.mujoco.impratio",
    "plant.mujoco.wheel_friction",
    "plant.mujoco.wheel_mass",
    "plant.mujoco.settle_time",
    "plant.mujoco.tip_angle",
    "plant.mujoco.joint_limits",
    "plant.mujoco.sliding_friction",
)


def keys_under(prefix: str) -> tuple[str, ...]:
    """The keys directly under ``prefix`` of :data:`SCENARIO_KEYS` (``""``: the top level)."""
    head = f"{prefix}." if prefix else ""
    return tuple(
        k[len(head) :] for k in SCENARIO_KEYS if k.startswith(head) and "." not in k[len(head) :]
    )


_TOP = keys_under("")
_ROBOT = keys_under("robot")
_LIMITS = keys_under("limits")
#: reference.base types: (required keys, optional keys)
_BASE_TYPES = {
    "circle": (("center", "radius", "speed"), ("phase",)),
    "line": (("start", "heading_deg", "speed"), ()),
    "lemniscate": (("center", "size", "period"), ()),
    "waypoints": (("file",), ("speed",)),
}
_ARM_REF = keys_under("reference.arms.*")
#: reference.ee.NAME types: (required keys, optional keys) besides the common ones
_EE_TYPES = {
    "circle": (("center", "radius", "speed", "normal"), ()),
    "line": (("start", "end", "speed"), ()),
    "waypoints": ((), ("points", "file")),
}
_EE_COMMON = ("frame", "type", "relative_to", "orientation", "settle")
#: ``[reference.ee.NAME] settle`` [s]: the time before an end-effector task's errors count
EE_SETTLE = 2.0
_INITIAL = keys_under("initial")
_EVENT = keys_under("uncertainty[]")
_REPORT = keys_under("report")
# : the keys of one [[report.study]] table (checked by
# :func:`mmctrl.studies.parameter.parse_studies`)
STUDY_KEYS = keys_under("report.study[]")
assert {k for r, o in _EE_TYPES.values() for k in (*r, *o)} | set(_EE_COMMON) == set(
    keys_under("reference.ee.*")
)
assert {k for r, o in _BASE_TYPES.values() for k in (*r, *o)} == set(
    keys_under("reference.base")
) - {"type"}


def event_limit_notes(
    robot: Any, events: Sequence[Any], effort: Sequence[float], velocity: Sequence[float]
) -> list[str]:
    """One line per arm joint that an uncertainty event loads beyond its effort limit: a
    disturbance larger than the limit, or a viscous friction that at the joint's velocity
    limit (1 rad/s or 1 m/s when it has none) would take more than the limit. A scalar
    ``friction`` or ``disturbance`` applies to every coordinate, so a value sized for the
    base can swamp a small joint (Fetch's 0.32 N m head).

    ``robot``; ``events``: the scenario's :class:`~mmctrl.plants.reduced.UncertaintyEvent`;
    ``effort``, ``velocity``: the actuators' limits in ``tau_names`` order (``inf``: none).
    The base coordinates (v, omega) are not compared: their forces reach the wheels through
    B̄.
    """
    lines = []
    for i, event in enumerate(events):
        for key in ("friction", "disturbance"):
            values = getattr(event, key, None)
            if values is None:
                continue
            values = np.broadcast_to(np.asarray(values, dtype=float), (robot.n,))
            over = []
            for k, joint in enumerate(robot.arm_joints, start=2):
                limit = float(effort[k])
                speed = float(velocity[k]) if math.isfinite(float(velocity[k])) else 1.0
                load = abs(float(values[k])) * (speed if key == "friction" else 1.0)
                if math.isfinite(limit) and load > limit:
                    over.append(f"{joint} ({load:.3g} > {limit:.3g})")
            if over:
                what = "friction at the velocity limit" if key == "friction" else key
                lines.append(
                    f"uncertainty.{i}.{key}: the {what} exceeds the effort limit of "
                    f"{', '.join(over[:6])}{' and more' if len(over) > 6 else ''}; a scalar "
                    "applies to every coordinate: give one value per coordinate"
                )
    return lines


@dataclasses.dataclass(frozen=True, eq=False)
class Scenario:
    """A validated scenario table: data only; :mod:`mmctrl.studies.assembly` turns it into the
    objects of a run (robot, reference, controllers, plant)."""

    table: dict[str, Any]
    source: str = "<scenario>"
    base_dir: Path = dataclasses.field(default_factory=Path.cwd)
    #: the values changed by :meth:`with_value` since the file was read, in order
    #: (dotted key -> value; a key changed twice keeps its last value)
    overrides: tuple[tuple[str, Any], ...] = ()
    #: dotted key -> how it was changed after loading (``"--set dt=0.01"``), for errors
    origins: Mapping[str, str] = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        self._check_static()

    # ----------------------------------------------------------- construction
    @classmethod
    def from_dict(
        cls,
        table: Mapping[str, Any],
        *,
        source: str = "<scenario>",
        base_dir: str | os.PathLike[str] | None = None,
    ) -> Scenario:
        return cls(copy.deepcopy(dict(table)), source, Path(base_dir) if base_dir else Path.cwd())

    @property
    def name(self) -> str:
        return str(self.table["name"])

    @property
    def duration(self) -> float:
        return float(self.table["duration"])

    @property
    def dt(self) -> float:
        return float(self.table["dt"])

    @property
    def controller_names(self) -> list[str]:
        return list(self.table.get("controllers", {}))

    def with_value(self, key: str, value: Any, origin: str | None = None) -> Scenario:
        """A copy with the value at a dotted ``key`` replaced (``initial.pose.2``).

        ``origin`` (e.g. ``"--set dt=0.01"``) is what errors about this key name instead
        of the scenario file.
        """
        table = copy.deepcopy(self.table)
        parts = key.split(".")
        if parts[0] == "limits" and len(parts) == 2:
            table.setdefault("limits", {})  # --set limits.memory=... needs no [limits] table
        if parts[0] == "plant" and len(parts) == 2 and parts[1] in ("engine", "joint_ranges"):
            table.setdefault("plant", {})  # --plant mujoco needs no [plant] table
        if parts[0] == "controllers" and len(parts) >= 3:
            from ..controllers import CONTROLLERS

            listed = table.setdefault("controllers", {})
            if isinstance(listed, dict) and parts[1] in CONTROLLERS:
                listed.setdefault(parts[1], {})  # a built-in's gain needs no table of its own
            elif isinstance(listed, dict) and parts[1] not in listed:
                names = list(dict.fromkeys([*CONTROLLERS, *listed]))
                raise ScenarioError(
                    f"{origin or self.source}: {key}: {parts[1]!r} is no controller (built in: "
                    f"{', '.join(CONTROLLERS)}; this scenario's: {', '.join(listed) or 'none'})"
                    f"{did_you_mean(parts[1].lower(), names)}"
                )
        tables = ("actuators", "sensors", "mujoco")
        if parts[0] == "plant" and len(parts) >= 3 and parts[1] in tables:
            plant = table.setdefault("plant", {})  # nor --set plant.sensors.seed=1 a table
            if isinstance(plant, dict):
                sub = plant.setdefault(parts[1], {})
                if (
                    isinstance(sub, dict)
                    and len(parts) == 4
                    and parts[2]
                    in (
                        "effort",
                        "velocity",
                        "rate",
                        "lag",
                        "noise",
                        "encoder_counts",
                    )
                ):
                    sub.setdefault(parts[2], {})
        source = origin or self.source
        node: Any = table
        for i, part in enumerate(parts[:-1]):
            node = _child(node, part, ".".join(parts[: i + 1]), source)
        last = parts[-1]
        if isinstance(node, list):
            index = _index(node, last, key, source)
            node[index] = value
        elif isinstance(node, dict):
            node[last] = value
        else:
            raise ScenarioError(f"{source}: {key}: {parts[-2]} holds no keys")
        overrides = (*((k, v) for k, v in self.overrides if k != key), (key, value))
        origins = dict(self.origins)
        if origin is not None:
            origins[key] = origin
        return dataclasses.replace(self, table=table, overrides=overrides, origins=origins)

    def override_dict(self) -> dict[str, Any]:
        """The overrides as a JSON-ready mapping (a value JSON cannot hold as its text)."""
        return {key: json.loads(json.dumps(v, default=str)) for key, v in self.overrides}

    def override_lines(self) -> list[str]:
        """The overrides as ``key = value`` lines (values as TOML literals)."""
        return [f"{key} = {json.dumps(value, default=str)}" for key, value in self.overrides]

    def value(self, key: str) -> Any:
        node: Any = self.table
        parts = key.split(".")
        for i, part in enumerate(parts):
            node = _child(node, part, ".".join(parts[: i + 1]), self.source)
        return node

    # --------------------------------------------------------------- checking
    def checker(self) -> Checker:
        """The :class:`Checker` of this scenario's values: errors name the key and the file,
        or the ``--set`` that changed it."""
        return Checker(self.source, self.origins)

    def _check_static(self) -> None:
        c = self.checker()
        t = c.table(
            self.table, "", _TOP, ("name", "duration", "dt", "robot", "reference", "initial")
        )
        c.text(t["name"], "name")
        if "description" in t:
            c.text(t["description"], "description")
        robot = c.table(t["robot"], "robot", _ROBOT, ("urdf",))
        c.text(robot["urdf"], "robot.urdf")
        if "wheels" in robot:
            c.names(robot["wheels"], "robot.wheels", 2)
        if "limits" in t:
            c.table(t["limits"], "limits", _LIMITS)  # numbers: NUMERIC_KEYS
        if "package_dirs" in robot:
            c.names(robot["package_dirs"], "robot.package_dirs")
        if "plant" in t:
            self._check_plant(c, t["plant"])
        if "arms" in robot:
            arms = c.table(robot["arms"], "robot.arms", None)
            for arm, joints in arms.items():
                c.names(joints, f"robot.arms.{arm}")
        if "command_filter" in t and not isinstance(t["command_filter"], bool):
            raise c.fail("command_filter", "must be true or false")
        for flag in ("auto_lock_casters", "repair_inertia"):
            if flag in robot and not isinstance(robot[flag], bool):
                raise c.fail(f"robot.{flag}", "must be true or false")
        if "lock" in robot:
            c.table(robot["lock"], "robot.lock", None)
        if "supports" in robot:
            supports = robot["supports"]
            if not isinstance(supports, list) or not supports:
                raise c.fail("robot.supports", "must be a list of [x, y] points [m]")
            rng = NUMERIC_KEYS["robot.supports.*"][0]
            for i, point in enumerate(supports):
                if not isinstance(point, list) or len(point) not in (2, 3):
                    raise c.fail(
                        f"robot.supports[{i}]",
                        f"must be [x, y] [m] or [x, y, stiffness], got {shown(point)}",
                    )
                for j, value in enumerate(point):
                    c.number(
                        value, f"robot.supports[{i}][{j}]", rng if j < 2 else CONTACT_STIFFNESS
                    )
        if "contact_stiffness" in robot:
            table = c.table(robot["contact_stiffness"], "robot.contact_stiffness", None)
            for name, value in table.items():
                c.number(value, f"robot.contact_stiffness.{name}", CONTACT_STIFFNESS)
        given = [float(p[2]) for p in robot.get("supports", []) if len(p) > 2]
        given += [float(v) for v in robot.get("contact_stiffness", {}).values()]
        if given and max(given + [1.0]) > CONTACT_RATIO * min(given + [1.0]):
            key = "robot.contact_stiffness" if "contact_stiffness" in robot else "robot.supports"
            raise c.fail(
                key,
                f"the stiffest contact ({max(given + [1.0]):g}) is more than {CONTACT_RATIO:g} "
                f"times as stiff as the softest ({min(given + [1.0]):g}, the default 1 "
                "counted): the softer would sink that many times deeper",
            )
        ref = c.table(t["reference"], "reference", keys_under("reference"), ("base",))
        base = c.table(
            ref["base"],
            "reference.base",
            keys_under("reference.base"),
            ("type",),
        )
        kind = c.text(base["type"], "reference.base.type", list(_BASE_TYPES))
        required, optional = _BASE_TYPES[kind]
        c.table(base, "reference.base", ("type", *required, *optional), required)
        if "arms" in ref:
            for arm, spec in c.table(ref["arms"], "reference.arms", None).items():
                c.table(spec, f"reference.arms.{arm}", _ARM_REF)
        if "ee" in ref:
            for task, spec in c.table(ref["ee"], "reference.ee", None).items():
                self._check_ee(c, f"reference.ee.{task}", spec)
        initial = c.table(t["initial"], "initial", _INITIAL, ("pose",))
        c.vector(initial["pose"], "initial.pose", 3)
        if "arms" in initial:
            c.table(initial["arms"], "initial.arms", None)
        events = t.get("uncertainty", [])
        if not isinstance(events, list):
            raise c.fail("uncertainty", "must be an array of tables ([[uncertainty]])")
        for i, event in enumerate(events):
            e = c.table(event, f"uncertainty.{i}", _EVENT, ("time",))
            for key in ("link_mass", "link_inertia"):
                if key in e:
                    c.table(e[key], f"uncertainty.{i}.{key}", None)
        if "report" in t:
            rep = c.table(t["report"], "report", _REPORT)
            for key in ("claims", "notes"):
                if key in rep:
                    c.names(rep[key], f"report.{key}")
        controllers = t.get("controllers", {})
        c.table(controllers, "controllers", None)
        for name, params in controllers.items():
            c.table(params, f"controllers.{name}", None)
        for key, value, rng, shape in numeric_values(t):
            if shape == "table" and isinstance(value, Mapping):
                continue  # its entries are the key's ".*" values
            if shape == "vector" or (shape == "either" and isinstance(value, (list, tuple))):
                c.vector(value, key)
            else:
                c.number(value, key, rng)
        dt, duration = float(t["dt"]), float(t["duration"])
        if dt > duration:
            raise c.fail("dt", f"control period {dt:g} s exceeds the duration {duration:g} s")
        if not duration / dt <= MAX_STEPS:  # a budget on memory comes on top of this
            raise c.fail(
                "dt" if "dt" in c.origins else "duration",
                f"duration {duration:g} s at dt = {dt:g} s is {duration / dt:.3g} control steps, "
                f"more than 2^53 (= {MAX_STEPS:.3g}) can be counted",
            )
        self._check_controllers(c, controllers)

    def _check_ee(self, c: Checker, key: str, value: Any) -> None:
        """One ``[reference.ee.NAME]`` table: keys by type, texts, vector sizes and the
        waypoint rows (the frame and the joints: :func:`mmctrl.studies.assembly.build`,
        against the robot; the other numbers: the :data:`NUMERIC_KEYS` loop)."""
        spec = c.table(value, key, keys_under("reference.ee.*"), ("frame", "type"))
        c.text(spec["frame"], f"{key}.frame")
        kind = c.text(spec["type"], f"{key}.type", list(_EE_TYPES))
        required, optional = _EE_TYPES[kind]
        c.table(spec, key, (*_EE_COMMON, *required, *optional), required)
        if "relative_to" in spec:
            c.text(spec["relative_to"], f"{key}.relative_to", ("world", "base"))
        if "orientation" in spec:
            c.text(spec["orientation"], f"{key}.orientation", ("hold", "free"))
        for name in ("center", "normal", "start", "end"):
            if name in spec:
                vector = c.vector(spec[name], f"{key}.{name}", 3)
                if name == "normal" and not np.any(vector != 0.0):
                    raise c.fail(f"{key}.normal", "must not be zero")
        if kind == "line" and list(spec["start"]) == list(spec["end"]):
            raise c.fail(f"{key}.end", "must differ from start")
        if kind == "waypoints":
            if ("points" in spec) == ("file" in spec):
                raise c.fail(key, "give points = [[t, x, y, z], ...] or file (one of the two)")
            if "file" in spec:
                c.text(spec["file"], f"{key}.file")
            else:
                self._check_ee_points(c, f"{key}.points", spec["points"])

    def _check_ee_points(self, c: Checker, key: str, points: Any) -> None:
        """``points = [[t, x, y, z], ...]``: 2 rows or more (at most
        :data:`mmctrl.limits.MAX_TRAJECTORY_ROWS`), of 4 numbers, times strictly increasing."""
        from ..limits import MAX_TRAJECTORY_ROWS

        if not isinstance(points, list) or len(points) < 2:
            raise c.fail(key, "must be a list of 2 or more [t, x, y, z] rows")
        if len(points) > MAX_TRAJECTORY_ROWS:
            raise c.fail(key, f"more than {MAX_TRAJECTORY_ROWS} rows")
        times = [float(c.vector(row, f"{key}[{i}]", 4)[0]) for i, row in enumerate(points)]
        for i in range(1, len(times)):
            if not times[i] > times[i - 1]:
                raise c.fail(
                    f"{key}[{i}]",
                    f"t = {times[i]:g} s must be after the previous row's {times[i - 1]:g} s",
                )

    def _check_plant(self, c: Checker, value: Any) -> None:
        """``[plant.actuators]`` and ``[plant.sensors]``: keys and types (numbers: the
        :data:`NUMERIC_KEYS` loop; joint names: :func:`mmctrl.studies.assembly.make_actuators`,
        against the robot)."""
        plant = c.table(value, "plant", keys_under("plant"))
        if "actuators" in plant:
            act = c.table(plant["actuators"], "plant.actuators", keys_under("plant.actuators"))
            if "limits" in act:
                c.text(act["limits"], "plant.actuators.limits", LIMIT_SOURCES)
            for key in ("effort", "velocity"):
                if key in act:
                    c.table(act[key], f"plant.actuators.{key}", None)
        if "sensors" in plant:
            sen = c.table(plant["sensors"], "plant.sensors", keys_under("plant.sensors"))
            for key in ("noise", "encoder_counts"):
                if key in sen:
                    c.table(sen[key], f"plant.sensors.{key}", keys_under(f"plant.sensors.{key}"))
            if "pose" in sen.get("noise", {}):
                c.vector(sen["noise"]["pose"], "plant.sensors.noise.pose", 3)
        if "engine" in plant:
            c.text(plant["engine"], "plant.engine", PLANT_ENGINES)
            if plant["engine"] == "mujoco":
                from ..plants.mujoco import mujoco_available

                if not mujoco_available():
                    raise c.fail(
                        "plant.engine",
                        '"mujoco" needs the mujoco package, which does not import here '
                        "(pip install 'mujoco>=4.1')",
                    )
        if "joint_ranges" in plant:
            c.text(plant["joint_ranges"], "plant.joint_ranges", JOINT_RANGES)
        if "mujoco" in plant:
            self._check_mujoco(c, plant)

    def _check_mujoco(self, c: Checker, plant: Mapping[str, Any]) -> None:
        """``[plant.mujoco]``: keys, types and the settings' own checks (numbers: the
        :data:`NUMERIC_KEYS` loop); ``dt`` a whole number of MuJoCo timesteps."""
        from ..plants.mujoco import CONES, INTEGRATORS, SLIDING_FRICTION, MujocoSettings

        table = c.table(plant["mujoco"], "plant.mujoco", keys_under("plant.mujoco"))
        texts = (("integrator", INTEGRATORS), ("cone", CONES))
        for key, choices in (*texts, ("sliding_friction", SLIDING_FRICTION)):
            if key in table:
                c.text(table[key], f"plant.mujoco.{key}", choices)
        if "joint_limits" in table and not isinstance(table["joint_limits"], bool):
            raise c.fail("plant.mujoco.joint_limits", "must be true or false")
        if "joint_limits" in table and table["joint_limits"] != (self.joint_ranges == "urdf"):
            ranges = plant.get("joint_ranges")
            said = f'"{ranges}"' if ranges is not None else '"urdf" (the default)'
            raise c.fail(
                "plant.mujoco.joint_limits",
                f"{str(table['joint_limits']).lower()} contradicts plant.joint_ranges = {said}; "
                "set plant.joint_ranges alone (it sets both plants)",
            )
        for key, value in table.items():  # the ranges first, before the settings' checks
            size = {"solref": 2, "solimp": 5}.get(key)
            if size is not None:
                c.vector(value, f"plant.mujoco.{key}", size)
            elif f"plant.mujoco.{key}" in NUMERIC_KEYS:
                c.number(value, f"plant.mujoco.{key}")
        try:
            settings = MujocoSettings.from_table(table)
        except MmctrlError as exc:
            raise c.fail("plant.mujoco", str(exc).removeprefix("[plant.mujoco] ")) from None
        raw, h = self.table.get("dt"), settings.timestep
        # a dt that is not a finite number > 0 is refused by its own check, not here
        dt = float(raw) if isinstance(raw, (int, float)) and 0 < raw < math.inf else math.nan
        ratio = dt / h
        if math.isfinite(ratio) and abs(round(ratio) * h - dt) > 1e-9 * max(dt, 1.0):
            raise c.fail(
                "plant.mujoco.timestep",
                f"dt = {dt:g} s must be a whole number of MuJoCo timesteps ({h:g} s)",
            )

    @property
    def joint_ranges(self) -> str:
        """``[plant] joint_ranges``: ``"urdf"`` (the default: both plants keep the arm joints
        within their URDF ranges) or ``"none"``."""
        plant = self.table.get("plant", {})
        return str(plant.get("joint_ranges", "urdf")) if isinstance(plant, Mapping) else "urdf"

    @property
    def plant_engine(self) -> str:
        """``[plant] engine``: ``"reduced"`` (the default) or ``"mujoco"``."""
        return str(self.table.get("plant", {}).get("engine", "reduced"))

    @property
    def command_filter(self) -> bool:
        """``command_filter``: whether the controllers shape their kinematic command by the
        command filter (:mod:`mmctrl.controllers.command`) unless their table says
        otherwise; true by default (case-a and case-b set false: the paper's demands)."""
        return bool(self.table.get("command_filter", True))

    def supports(self) -> list[tuple[float, ...]] | None:
        """``[robot] supports``: the declared support points ``(x, y)`` [m] of P0's frame
        for the MuJoCo plant (:func:`mmctrl.plants.mujoco.support_points`), each with its
        stiffness as a third entry where given (``(x, y, k)``), None if not set."""
        points = self.table["robot"].get("supports")
        return None if points is None else [tuple(float(v) for v in p) for p in points]

    def contact_stiffness(self) -> dict[str, float]:
        """``[robot] contact_stiffness``: ground contacts' stiffness relative to the default
        contact's, by name (:func:`mmctrl.plants.mujoco.contact_stiffness`; empty if not
        set)."""
        table = self.table["robot"].get("contact_stiffness", {})
        return {str(k): float(v) for k, v in table.items()}

    def _check_controllers(self, c: Checker, controllers: Mapping[str, Any]) -> None:
        """Each known controller's table against its parameter dataclass (no robot needed)."""
        from ..controllers import CONTROLLERS

        for name, params in controllers.items():
            entry = CONTROLLERS.get(name)
            if entry is None:
                continue  # named when the controller is made
            try:
                entry[1].from_mapping(params)
            except MmctrlError as exc:
                raise self.controller_error(name, exc) from None

    def controller_error(self, name: str, exc: MmctrlError) -> ScenarioError:
        """The one-line error about controller ``name``'s table, from the parameter error
        ``exc`` (naming the key, and the file or the ``--set`` that gave it)."""
        field = getattr(exc, "field", None)
        key = f"controllers.{name}" + (f".{field}" if field else "")
        return ScenarioError(f"{self.checker().where(key)}: controllers.{name}: {exc}")

    # ----------------------------------------------------------- derived values
    def robot_spec(self) -> dict[str, Any]:
        """The ``[robot]`` table with ``source`` resolved (a path relative to the file)."""
        from ..model.robot import BUNDLED_ROBOTS

        spec = dict(self.table["robot"])
        urdf = spec.pop("urdf")
        source = urdf
        candidate = Path(urdf) if Path(urdf).is_absolute() else self.base_dir / urdf
        if urdf not in BUNDLED_ROBOTS and (candidate.exists() or urdf.endswith(".urdf")):
            source = os.path.abspath(candidate)  # logs keep it: valid from any folder
        if "package_dirs" in spec:  # relative to the scenario file
            spec["package_dirs"] = [
                os.path.abspath(self.base_dir / d) for d in spec["package_dirs"]
            ]
        return {"source": source, **spec}

    @property
    def memory_budget(self) -> float:
        """``[limits] memory`` [bytes], default :data:`mmctrl.limits.MEMORY_BUDGET`."""
        from ..limits import MEMORY_BUDGET

        return float(self.table.get("limits", {}).get("memory", MEMORY_BUDGET))

    @property
    def max_substeps(self) -> int:
        """``[limits] substeps``, default :data:`mmctrl.limits.MAX_SUBSTEPS`."""
        from ..limits import MAX_SUBSTEPS

        return int(self.table.get("limits", {}).get("substeps", MAX_SUBSTEPS))

    @property
    def max_mujoco_steps(self) -> int:
        """``[limits] mujoco_steps``, default :data:`mmctrl.limits.MAX_MUJOCO_STEPS`."""
        from ..limits import MAX_MUJOCO_STEPS

        return int(self.table.get("limits", {}).get("mujoco_steps", MAX_MUJOCO_STEPS))

    def with_package_dirs(self, folders: Sequence[str | os.PathLike[str]]) -> Scenario:
        """A copy whose ``[robot] package_dirs`` starts with ``folders`` (made absolute)."""
        if not folders:
            return self
        table = copy.deepcopy(self.table)
        robot = table["robot"]
        robot["package_dirs"] = [
            *(os.path.abspath(f) for f in folders),
            *robot.get("package_dirs", []),
        ]
        return dataclasses.replace(self, table=table)

    def controller_params(self, name: str) -> dict[str, Any]:
        """The scenario's ``[controllers.NAME]`` table of ``name``: ``{}`` (its defaults)
        for a built-in controller the scenario does not list (any built-in runs on any
        scenario; the list is what ``run`` and ``compare`` run without ``--controllers``)."""
        from ..controllers import CONTROLLERS

        controllers = self.table.get("controllers", {})
        if name not in controllers:
            if name in CONTROLLERS:
                return {}
            raise ScenarioError(
                f"controller {name!r} is no controller of mmctrl (built in: "
                f"{', '.join(CONTROLLERS)}; this scenario's: "
                f"{', '.join(controllers) or 'none'}; {self.source})"
                f"{did_you_mean(name.lower(), list(dict.fromkeys([*CONTROLLERS, *controllers])))}"
            )
        return dict(controllers[name])


def _index(node: list[Any], part: str, key: str, source: str) -> int:
    try:
        index = int(part)
    except ValueError:
        raise ScenarioError(f"{source}: {key}: {part!r} is not a list index") from None
    if not -len(node) <= index < len(node):
        raise ScenarioError(f"{source}: {key}: index {index} out of range (0..{len(node) - 1})")
    return index


def _child(node: Any, part: str, key: str, source: str) -> Any:
    if isinstance(node, list):
        return node[_index(node, part, key, source)]
    if isinstance(node, dict):
        if part not in node:
            raise ScenarioError(
                f"{source}: {key}: no such key; keys here: {', '.join(map(str, node)) or 'none'}"
            )
        return node[part]
    raise ScenarioError(f"{source}: {key}: {type(node).__name__} value holds no keys")


def toml_literal(text: str, origin: str = "--set") -> Any:
    """A ``--set`` value: a TOML literal (number, string, array, boolean) or bare text;
    one nested deeper than :data:`mmctrl.limits.MAX_TOML_DEPTH` or holding an integer
    beyond 64 bits is refused (ScenarioError, its message beginning with ``origin``).

    ``text``: the value as given.
    """
    from ..limits import MAX_TOML_DEPTH, check_toml_value

    try:
        value = tomllib.loads(f"value = {text}")["value"]
    except (tomllib.TOMLDecodeError, ValueError):  # ValueError: a 5,000-digit integer
        return text
    except RecursionError:
        raise ScenarioError(
            f"{origin}: nested deeper than {MAX_TOML_DEPTH} arrays and tables "
            "(mmctrl.limits.MAX_TOML_DEPTH)"
        ) from None
    check_toml_value(value, origin, ScenarioError)
    return value


def apply_overrides(
    scenario: Scenario, items: Sequence[str], duration: float | None = None
) -> Scenario:
    """``scenario`` with each ``KEY=VALUE`` of ``--set`` (and ``--duration``) applied.

    Errors about these values name the ``--set`` they came from, not the file.

    ``items``: the ``--set`` arguments (the one parser of ``--set`` for every command: an
    item without ``=`` or with a blank key is refused); ``duration``: ``--duration`` [s].
    """
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ScenarioError(f"--set {item!r}: expected KEY=VALUE")
        key = key.strip()
        origin = clip(f"--set {key}={value.strip()}")  # a 100 kB value: its head and tail
        scenario = scenario.with_value(key, toml_literal(value.strip(), origin), origin=origin)
    if duration is not None:
        scenario = scenario.with_value("duration", duration, origin=f"--duration {duration:g}")
    return scenario


def load_scenario(source: str | os.PathLike[str]) -> Scenario:
    """A scenario from a TOML file path or a built-in name (``case-a``, ``case-b``).

    ``source``: the file path or the name.
    """

    text = os.fspath(source)
    path = Path(text)
    named = path.suffix == ".toml" or os.sep in text  # a file, not a built-in name
    if not path.exists() or (path.is_dir() and not named):
        if named:
            raise ScenarioError(f"{text}: scenario file does not exist")
        path = builtin_scenario_path(text)
    from ..limits import load_user_toml  # bounded, regular files only (a BOM is dropped)

    table = load_user_toml(path, str(path), error=ScenarioError)
    return Scenario(table, str(path), path.parent)
