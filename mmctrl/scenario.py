"""Scenarios: a robot, a reference, an initial state, uncertainty events and controllers.

A scenario is a TOML file (the built-in ones, ``case-a`` and ``case-b``, ship in
``mmctrl/scenarios/``). Its keys::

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
    [robot.lock]               # optional: joint -> value [rad or m]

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

    [controllers.hsmnn]        # one table per controller, keys = its parameters
    kinematic = "tsai"

Unknown keys, wrong types and missing values raise :class:`ScenarioError` naming the
key and the file. A :class:`Scenario` keeps the validated table, so a copy with one
value changed (``with_value("controllers.hsmnn.k_v", 5.0)``) is cheap: the sweeps use it.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import os
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .errors import MmctrlError, ScenarioError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = [
    "BUILTIN_SCENARIOS",
    "Scenario",
    "builtin_scenario_path",
    "load_scenario",
]

_HERE = Path(__file__).resolve().parent / "scenarios"


def _builtin() -> dict[str, Path]:
    return {p.stem: p for p in sorted(_HERE.glob("*.toml"))}


BUILTIN_SCENARIOS: tuple[str, ...] = tuple(_builtin())


def builtin_scenario_path(name: str) -> Path:
    found = _builtin().get(name)
    if found is None:
        raise ScenarioError(
            f"unknown scenario {name!r}: not a file and not a built-in scenario "
            f"({', '.join(_builtin())})"
        )
    return found


# ------------------------------------------------------------------ schema checking

Number = (int, float)


class _Checker:
    """Walks a TOML table, checking keys and types; errors name the key and file."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, key: str, problem: str) -> ScenarioError:
        return ScenarioError(f"{self.source}: {key}: {problem}")

    def table(
        self, value: Any, key: str, allowed: Sequence[str], required: Sequence[str] = ()
    ) -> dict[str, Any]:
        if not isinstance(value, Mapping):
            raise self.fail(key, f"must be a table, got {type(value).__name__}")
        for k in value:
            if k not in allowed:
                raise self.fail(
                    f"{key}.{k}" if key else k,
                    f"unknown key; allowed: {', '.join(allowed)}",
                )
        for k in required:
            if k not in value:
                raise self.fail(f"{key}.{k}" if key else k, "missing value")
        return dict(value)

    def number(
        self, value: Any, key: str, *, positive: bool = False, minimum: float | None = None
    ) -> float:
        if isinstance(value, bool) or not isinstance(value, Number):
            raise self.fail(key, f"must be a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise self.fail(key, f"must be finite, got {value}")
        if positive and value <= 0:
            raise self.fail(key, f"must be > 0, got {value:g}")
        if minimum is not None and value < minimum:
            raise self.fail(key, f"must be >= {minimum:g}, got {value:g}")
        return value

    def vector(
        self, value: Any, key: str, size: int | None = None, broadcast: bool = False
    ) -> np.ndarray:
        if broadcast and isinstance(value, Number) and not isinstance(value, bool):
            if size is None:
                raise self.fail(key, "a single number needs a known size")
            return np.full(size, self.number(value, key))
        if not isinstance(value, (list, tuple)):
            raise self.fail(key, f"must be a list of numbers, got {value!r}")
        out = np.array([self.number(v, f"{key}[{i}]") for i, v in enumerate(value)], dtype=float)
        if size is not None and out.size != size:
            raise self.fail(key, f"must have {size} entries, got {out.size}")
        return out

    def text(self, value: Any, key: str, choices: Sequence[str] | None = None) -> str:
        if not isinstance(value, str):
            raise self.fail(key, f"must be text, got {value!r}")
        if choices is not None and value not in choices:
            raise self.fail(key, f"must be one of {', '.join(choices)}, got {value!r}")
        return value

    def names(self, value: Any, key: str, size: int | None = None) -> list[str]:
        if not isinstance(value, (list, tuple)) or not all(isinstance(v, str) for v in value):
            raise self.fail(key, f"must be a list of names, got {value!r}")
        if size is not None and len(value) != size:
            raise self.fail(key, f"must have {size} names, got {len(value)}")
        return list(value)


_TOP = (
    "name",
    "description",
    "duration",
    "dt",
    "substeps",
    "seed",
    "robot",
    "reference",
    "initial",
    "uncertainty",
    "controllers",
    "report",
)
_ROBOT = ("urdf", "wheels", "arms", "lock", "radius", "half_track", "package_dirs")
_BASE_TYPES = {
    "circle": (("center", "radius", "speed"), ("phase",)),
    "line": (("start", "heading_deg", "speed"), ()),
    "lemniscate": (("center", "size", "period"), ()),
}
_ARM_REF = ("offset", "amplitude", "frequency", "phase")
_INITIAL = ("pose", "arms", "velocity")
_EVENT = ("time", "link_mass", "link_inertia", "friction", "disturbance")


@dataclasses.dataclass(frozen=True, eq=False)
class Scenario:
    """A validated scenario table; :meth:`build` turns it into simulation objects."""

    table: dict[str, Any]
    source: str = "<scenario>"
    base_dir: Path = dataclasses.field(default_factory=Path.cwd)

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

    def with_value(self, key: str, value: Any) -> Scenario:
        """A copy with the value at a dotted ``key`` replaced (``initial.pose.2``)."""
        table = copy.deepcopy(self.table)
        parts = key.split(".")
        node: Any = table
        for i, part in enumerate(parts[:-1]):
            node = _child(node, part, ".".join(parts[: i + 1]), self.source)
        last = parts[-1]
        if isinstance(node, list):
            index = _index(node, last, key, self.source)
            node[index] = value
        elif isinstance(node, dict):
            node[last] = value
        else:
            raise ScenarioError(f"{self.source}: {key}: {parts[-2]} holds no keys")
        return Scenario(table, self.source, self.base_dir)

    def value(self, key: str) -> Any:
        node: Any = self.table
        parts = key.split(".")
        for i, part in enumerate(parts):
            node = _child(node, part, ".".join(parts[: i + 1]), self.source)
        return node

    # --------------------------------------------------------------- checking
    def _check_static(self) -> None:
        c = _Checker(self.source)
        t = c.table(
            self.table, "", _TOP, ("name", "duration", "dt", "robot", "reference", "initial")
        )
        c.text(t["name"], "name")
        c.number(t["duration"], "duration", positive=True)
        dt = c.number(t["dt"], "dt", positive=True)
        if dt > float(t["duration"]):
            raise c.fail("dt", f"control period {dt:g} s exceeds the duration")
        if "substeps" in t and (not isinstance(t["substeps"], int) or t["substeps"] < 1):
            raise c.fail("substeps", f"must be an integer >= 1, got {t['substeps']!r}")
        if "seed" in t and (not isinstance(t["seed"], int) or isinstance(t["seed"], bool)):
            raise c.fail("seed", f"must be an integer, got {t['seed']!r}")
        robot = c.table(t["robot"], "robot", _ROBOT, ("urdf",))
        c.text(robot["urdf"], "robot.urdf")
        if "wheels" in robot:
            c.names(robot["wheels"], "robot.wheels", 2)
        if "package_dirs" in robot:
            c.names(robot["package_dirs"], "robot.package_dirs")
        for key in ("radius", "half_track"):
            if key in robot:
                c.number(robot[key], f"robot.{key}", positive=True)
        if "arms" in robot:
            arms = c.table(robot["arms"], "robot.arms", list(robot["arms"]))
            for arm, joints in arms.items():
                c.names(joints, f"robot.arms.{arm}")
        if "lock" in robot:
            lock = c.table(robot["lock"], "robot.lock", list(robot["lock"]))
            for joint, value in lock.items():
                c.number(value, f"robot.lock.{joint}")
        ref = c.table(t["reference"], "reference", ("base", "arms"), ("base",))
        base = c.table(
            ref["base"],
            "reference.base",
            ("type", *{k for r, o in _BASE_TYPES.values() for k in (*r, *o)}),
            ("type",),
        )
        kind = c.text(base["type"], "reference.base.type", list(_BASE_TYPES))
        required, optional = _BASE_TYPES[kind]
        c.table(base, "reference.base", ("type", *required, *optional), required)
        if "arms" in ref:
            for arm, spec in c.table(ref["arms"], "reference.arms", list(ref["arms"])).items():
                c.table(spec, f"reference.arms.{arm}", _ARM_REF)
        initial = c.table(t["initial"], "initial", _INITIAL, ("pose",))
        c.vector(initial["pose"], "initial.pose", 3)
        if "arms" in initial:
            c.table(initial["arms"], "initial.arms", list(initial["arms"]))
        events = t.get("uncertainty", [])
        if not isinstance(events, list):
            raise c.fail("uncertainty", "must be an array of tables ([[uncertainty]])")
        for i, event in enumerate(events):
            e = c.table(event, f"uncertainty.{i}", _EVENT, ("time",))
            c.number(e["time"], f"uncertainty.{i}.time", minimum=0.0)
            for key in ("link_mass", "link_inertia"):
                if key in e:
                    for link, value in c.table(
                        e[key], f"uncertainty.{i}.{key}", list(e[key])
                    ).items():
                        c.number(value, f"uncertainty.{i}.{key}.{link}")
        if "report" in t:
            rep = c.table(t["report"], "report", ("claims", "notes", "study"))
            for key in ("claims", "notes"):
                if key in rep:
                    c.names(rep[key], f"report.{key}")
        controllers = t.get("controllers", {})
        c.table(controllers, "controllers", list(controllers))
        for name, params in controllers.items():
            c.table(params, f"controllers.{name}", list(params))

    # --------------------------------------------------------------- building
    def robot_spec(self) -> dict[str, Any]:
        """The ``[robot]`` table with ``source`` resolved (a path relative to the file)."""
        from .robot import BUNDLED_ROBOTS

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
        return Scenario(table, self.source, self.base_dir)

    def load_robot(self, *, visuals: bool = False) -> Any:
        """The robot; its visual meshes are loaded only if ``visuals`` (something draws)."""
        from .robot import load_robot_spec

        try:
            return load_robot_spec(self.robot_spec(), visuals=visuals)
        except MmctrlError as exc:
            raise ScenarioError(f"{self.source}: robot: {exc}") from None

    def build(self, robot: Any = None, *, visuals: bool = False) -> Built:
        """Robot, reference, initial state and events, checked against the robot (its visual
        meshes loaded only if ``visuals``)."""
        from .plant import UncertaintyEvent
        from .reference import ArmSinusoids, Circle, Lemniscate, Line, Reference

        c = _Checker(self.source)
        robot = self.load_robot(visuals=visuals) if robot is None else robot
        t = self.table
        subsystems = robot.subsystems()
        n_arm = len(robot.arm_joints)

        base = t["reference"]["base"]
        kind = base["type"]
        if kind == "circle":
            base_ref: Any = Circle(
                tuple(c.vector(base["center"], "reference.base.center", 2)),  # type: ignore[arg-type]
                c.number(base["radius"], "reference.base.radius", positive=True),
                c.number(base["speed"], "reference.base.speed", positive=True),
                c.number(base.get("phase", 0.0), "reference.base.phase"),
            )
        elif kind == "line":
            base_ref = Line(
                tuple(c.vector(base["start"], "reference.base.start", 2)),  # type: ignore[arg-type]
                math.radians(c.number(base["heading_deg"], "reference.base.heading_deg")),
                c.number(base["speed"], "reference.base.speed", positive=True),
            )
        else:
            base_ref = Lemniscate(
                tuple(c.vector(base["center"], "reference.base.center", 2)),  # type: ignore[arg-type]
                c.number(base["size"], "reference.base.size", positive=True),
                c.number(base["period"], "reference.base.period", positive=True),
            )

        params = {k: np.zeros(n_arm) for k in _ARM_REF}
        arm_refs = t["reference"].get("arms", {})
        for arm, spec in arm_refs.items():
            idx = self._arm_indices(c, subsystems, arm, f"reference.arms.{arm}")
            for key in _ARM_REF:
                if key in spec:
                    params[key][idx - 2] = c.vector(
                        spec[key], f"reference.arms.{arm}.{key}", len(idx), broadcast=True
                    )
        reference = Reference(base_ref, ArmSinusoids(**params))

        initial = t["initial"]
        pose = c.vector(initial["pose"], "initial.pose", 3)
        coords = robot.coordinates((pose[0], pose[1], math.radians(pose[2])))
        arm_cols = robot.arm_coordinate_indices()
        for arm, values in initial.get("arms", {}).items():
            idx = self._arm_indices(c, subsystems, arm, f"initial.arms.{arm}")
            coords[arm_cols[idx - 2]] = c.vector(
                values, f"initial.arms.{arm}", len(idx), broadcast=True
            )
        eta0 = np.zeros(robot.n)
        if "velocity" in initial:
            eta0 = c.vector(initial["velocity"], "initial.velocity", robot.n)

        events = []
        for i, e in enumerate(t.get("uncertainty", [])):
            kwargs: dict[str, Any] = {
                "time": float(e["time"]),
                "link_mass": e.get("link_mass", {}),
                "link_inertia": e.get("link_inertia", {}),
            }
            for key in ("friction", "disturbance"):
                if key in e:
                    kwargs[key] = c.vector(
                        e[key], f"uncertainty.{i}.{key}", robot.n, broadcast=True
                    )
            events.append(UncertaintyEvent(**kwargs))
        try:
            from .plant import TruePlant

            TruePlant(robot, events)  # checks link names and sizes against the robot
        except MmctrlError as exc:
            raise ScenarioError(f"{self.source}: uncertainty: {exc}") from None
        return Built(robot, reference, coords, eta0, tuple(events))

    def _arm_indices(
        self, c: _Checker, subsystems: Mapping[str, np.ndarray], arm: str, key: str
    ) -> np.ndarray:
        if arm not in subsystems or arm == "base":
            known = [a for a in subsystems if a != "base"]
            raise c.fail(key, f"no arm {arm!r} on this robot; arms: {', '.join(known) or 'none'}")
        return np.asarray(subsystems[arm])

    def controller_params(self, name: str) -> dict[str, Any]:
        controllers = self.table.get("controllers", {})
        if name not in controllers:
            raise ScenarioError(
                f"{self.source}: controllers.{name}: not in this scenario; "
                f"controllers: {', '.join(controllers) or 'none'}"
            )
        return dict(controllers[name])

    def make_controller(self, name: str, nominal: Any) -> Any:
        from .controllers import CONTROLLERS, make_controller

        params = self.controller_params(name)
        entry = CONTROLLERS.get(name)
        takes_seed = entry is not None and "seed" in {f.name for f in dataclasses.fields(entry[1])}
        if takes_seed and "seed" in self.table and "seed" not in params:
            params["seed"] = self.table["seed"]
        try:
            return make_controller(name, nominal, **params)
        except MmctrlError as exc:
            raise ScenarioError(f"{self.source}: controllers.{name}: {exc}") from None


@dataclasses.dataclass(frozen=True)
class Built:
    """A scenario turned into the objects a simulation needs."""

    robot: Any
    reference: Any
    coords0: np.ndarray
    eta0: np.ndarray
    events: tuple[Any, ...]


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


def load_scenario(source: str | os.PathLike[str]) -> Scenario:
    """A scenario from a TOML file path or a built-in name (``case-a``, ``case-b``)."""
    text = os.fspath(source)
    path = Path(text)
    if not path.is_file():
        if path.suffix == ".toml" or os.sep in text:
            raise ScenarioError(f"{text}: scenario file does not exist")
        path = builtin_scenario_path(text)
    try:
        table = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"{path}: cannot read the scenario ({exc})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: not valid TOML ({exc})") from None
    return Scenario(table, str(path), path.parent)
