"""A second, independent plant: MuJoCo contact physics built from the robot's URDF.

The reduced plant (:class:`mmctrl.plants.reduced.TruePlant`) integrates the controllers' own model
class: wheels that roll without slipping and never leave the ground. :class:`MujocoPlant`
simulates the same URDF with MuJoCo's soft contacts instead, so wheels can slip, lift off
and the base can tip over (docs/plants.md describes the model and the cross-checks).

The MuJoCo model (:func:`build_spec`) is imported from the URDF with ``mujoco.MjSpec``, then:

* a free joint on the URDF root link, placed so that P0 lies on the ground (``z = r`` for a
  root link at axle height): a plain URDF import would weld the root link to the world;
* a ground plane and **explicit contact pairs** only: every URDF geom has its collisions off
  (a URDF wheel cylinder touches at its rim and scrubs; MuJoCo then discards them as
  visual-only), visuals and mesh geoms are dropped before the import (none is needed for
  physics, so no ``package://`` file is opened);
* a sphere of radius ``r`` in each driving-wheel body, paired with the ground with
  ``condim = 3`` and friction ``wheel_friction`` (default 1); while a wheel slides its pair
  is frictionless and the plant applies Coulomb's ``mu N`` against the slip
  (``sliding_friction``, :meth:`MujocoPlant.advance`);
* massless, frictionless (``condim = 1``) support spheres on the base: one per passive caster
  (:attr:`Robot.casters`), one per ground-touching sphere of the root link's visuals or
  collisions, the declared ``supports``, and for a robot with none of these two on the
  base's centre line (see :func:`support_points`), each with its own pair so it never
  takes the ground's friction;
* every ground pair the same force-penetration law (``solref`` None, the default:
  :meth:`MujocoPlant._set_const`), so the weight is shared as by equal springs;
* a ground pair (``condim = 3``, friction 1) for each primitive collision geom of the URDF
  root link that clears the ground at rest: its contact is the *chassis contact* of
  :meth:`MujocoPlant.validity`;
* one motor per entry of ``robot.tau_names`` (unit gear, no control or force limit);
* joints locked in mmctrl's model fixed at their lock values (the joint removed, the body
  turned by it), URDF damping, friction, stiffness and armature zeroed, the URDF's joint
  limits kept as MuJoCo's own (``joint_limits``, on by default, as the reduced plant's stops;
  their constraint as stiff as the contacts', ``solref``/``solimp``), equality constraints
  (``<mimic>``) removed, massless driving wheels given ``wheel_mass`` as thin discs when
  it is set, other massless moving links :data:`MASSLESS_LINK_FLOOR`, inertias
  repaired by mmctrl replaced by the repaired ones, and
  their diagonal raised by ``1e-12`` kg m^2 (the nearest valid inertia may be singular,
  which MuJoCo refuses).

Inertias come from the URDF's ``<inertial>`` elements only (never from geometry). SI units.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .._ranges import CONTACT_RATIO, CONTACT_STIFFNESS
from ..errors import (
    DimensionError,
    MmctrlError,
    ParameterError,
    RobotDescriptionError,
    did_you_mean,
)
from ..kernels.family import resolve_path
from ..kernels.mujoco import FAMILY as MUJOCO_KERNELS
from ..kernels.mujoco import OUT_SIZE as MUJOCO_OUT
from ..limits import MAX_MUJOCO_STEPS, check_mujoco_steps
from ..model.dynamics import input_matrix, selection_matrix
from ..model.robot import Robot
from ..model.supports import (
    SUPPORT_TOUCH,
    link_offset,
    root_link,
    root_primitives,
    support_points,
    urdf_root,
)
from .reduced import (
    OK,
    STATE_BEYOND_BOUNDS,
    STATE_NONFINITE,
    STATE_TIPPED,
    EventSchedule,
    Recorder,
    UncertaintyEvent,
    added_inertia,
    check_event,
    python_recorder,
)

if TYPE_CHECKING:
    from ..signals.log import SimulationLog

__all__ = [
    "CONES",
    "COULOMB_ITERATIONS",
    "COULOMB_TOLERANCE",
    "INTEGRATORS",
    "SLIDE_SPEED",
    "SLIDING_FRICTION",
    "STICK_SPEED",
    "SUPPORT_TOUCH",
    "MASSLESS_LINK_FLOOR",
    "MujocoPlant",
    "VALIDITY_SIGNALS",
    "MujocoSettings",
    "build_model",
    "build_spec",
    "check_wheel_mass",
    "contact_names",
    "contact_stiffness",
    "mujoco_available",
    "support_points",
]

#: ``[plant.mujoco] integrator`` and ``cone`` (MuJoCo's names)
INTEGRATORS = ("RK4", "implicitfast", "implicit", "Euler")
CONES = ("elliptic", "pyramidal")
#: ``[plant.mujoco] sliding_friction``: who computes a sliding wheel's friction
SLIDING_FRICTION = ("coulomb", "mujoco")
#: [m/s] a wheel whose contact point slips faster than this slides (Coulomb friction
#: ``mu N`` against the slip, MuJoCo's contact frictionless); MuJoCo's own friction holds
#: a rolling wheel to about 2 mm/s (docs/plants.md section 5)
SLIDE_SPEED = 0.02
#: [m/s] a sliding wheel slower than this (or whose slip turned back) sticks again
STICK_SPEED = 0.005
#: a sliding wheel's normal force under its own Coulomb force: the solve of
#: :meth:`MujocoPlant._step_sliding` stops when the normal forces change by at most this
#: fraction of the robot's weight, or after this many Newton steps
COULOMB_TOLERANCE = 1e-6
COULOMB_ITERATIONS = 20
_PREFIX = "mmctrl_"  # names of everything this module adds to the model
_INERTIA_FLOOR = 1e-12  # [kg m^2] added to the diagonal of a repaired inertia
#: [kg, kg m^2] mass and principal moments MuJoCo gets for a massless link that a joint
#: moves (the base robot's wheels): MuJoCo refuses massless moving bodies, and below about
#: 1e-8 its solver's residual on such a wheel is an acceleration it reports as unstable
MASSLESS_LINK_FLOOR = 1e-8
#: the names of :meth:`MujocoPlant.validity`, logged per tick by the simulator
VALIDITY_SIGNALS = (
    "slip_right",
    "slip_left",
    "lift_off_right",
    "lift_off_left",
    "lift_off",
    "roll",
    "pitch",
    "support_margin",
    "chassis_contact",
    "tipped",
)


class MujocoUnavailable(MmctrlError, ImportError):
    """The ``mujoco`` package cannot be imported."""


def _mujoco() -> Any:
    try:
        import mujoco
    except ImportError as exc:  # pragma: no cover - mujoco is a dependency
        raise MujocoUnavailable(
            f"the MuJoCo plant needs the mujoco package (pip install 'mujoco>=4.1'): {exc}"
        ) from None
    if mujoco.get_mju_user_warning() is None:
        # the plant reads MuJoCo's warning counters (advance's status, problem): without a
        # handler MuJoCo prints each warning and appends it to MUJOCO_LOG.TXT in the
        # working directory
        mujoco.set_mju_user_warning(_ignore_warning)
    return mujoco


def _ignore_warning(message: Any) -> None:
    """MuJoCo's warning handler while a plant is in use (a handler set before is kept)."""


def mujoco_available() -> bool:
    """True when ``mujoco`` can be imported (the reduced plant never needs it)."""
    try:
        _mujoco()
    except MujocoUnavailable:
        return False
    return True


@dataclasses.dataclass(frozen=True)
class MujocoSettings:
    """Contact and integration settings of the MuJoCo plant (``[plant.mujoco]``).

    * ``timestep`` h [s] and ``integrator`` (``RK4``; ``implicitfast`` needs h <= 1e-4 s
      for the arms to follow the reduced model);
    * ``cone`` (``elliptic``) and the solver ``tolerance``, ``iterations``,
      ``noslip_iterations``, ``impratio``;
    * ``solref`` ``(timeconst [s], dampratio)``, ``None`` for ``(2 h, 1)``, the stiffest
      contact MuJoCo allows at h; ``solimp`` ``(dmin, dmax, width [m], midpoint, power)``;
    * ``wheel_friction`` μ of the wheel-ground pairs (the supports are frictionless);
    * ``wheel_mass`` [kg]: the mass of each driving wheel that the URDF leaves massless,
      modelled as a thin uniform disc of the wheel radius r (``m r^2 / 2`` about the axle,
      ``m r^2 / 4`` across it); 0 keeps :data:`MASSLESS_LINK_FLOOR` (the pure model; such
      a wheel spins up without bound once it loses traction). The reduced model keeps its
      massless wheels: the difference is plant-model mismatch;
    * ``settle_time`` [s]: the base settles on its contacts for this long before t = 0,
      with the planar pose and the joints held (a zero-penetration start gives a slip
      spike);
    * ``tip_angle`` [rad]: roll or pitch beyond it counts as tipped over too (``None``, the
      default: only the geometric criterion, the projected centre of mass outside the
      support polygon, :meth:`MujocoPlant.support_margin`);
    * ``joint_limits``: keep the URDF's joint limits as MuJoCo's (on by default; a
      scenario sets it from ``[plant] joint_ranges``), their constraint with the contacts'
      ``solref`` and ``solimp`` (MuJoCo's default limit, a 20 ms time constant, lets a
      joint pushed at its effort limit sink far into its stop);
    * ``sliding_friction``: ``coulomb`` (a wheel that slides, :data:`SLIDE_SPEED`, gets
      Coulomb's ``mu N`` against its slip and a frictionless MuJoCo contact, until it
      sticks again, :data:`STICK_SPEED`) or ``mujoco`` (MuJoCo's own friction throughout:
      its convex cone raises a sliding contact's normal force with the slip, so the base
      hops and yaws too fast, docs/plants.md section 7).
    """

    timestep: float = 1e-3
    integrator: str = "RK4"
    cone: str = "elliptic"
    solref: tuple[float, float] | None = None
    solimp: tuple[float, float, float, float, float] = (0.99, 0.999, 0.001, 0.5, 2.0)
    tolerance: float = 1e-8
    iterations: int = 100
    noslip_iterations: int = 0
    impratio: float = 1.0
    wheel_friction: float = 1.0
    wheel_mass: float = 0.0
    settle_time: float = 0.1
    tip_angle: float | None = None
    joint_limits: bool = True
    sliding_friction: str = "coulomb"

    def __post_init__(self) -> None:
        for name in ("timestep", "tolerance", "impratio", "wheel_friction", "tip_angle"):
            value = getattr(self, name)
            if name == "tip_angle" and value is None:
                continue
            number = isinstance(value, (int, float)) and not isinstance(value, bool)
            if not (number and math.isfinite(value) and value > 0):
                raise ParameterError(f"[plant.mujoco] {name} must be a finite number > 0")
        for name in ("settle_time", "wheel_mass"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ParameterError(f"[plant.mujoco] {name} must be a number")
            if not (math.isfinite(value) and value >= 0):
                raise ParameterError(f"[plant.mujoco] {name} must be a finite number >= 0")
        if self.integrator not in INTEGRATORS:
            raise ParameterError(
                f"[plant.mujoco] integrator must be one of {', '.join(INTEGRATORS)}, "
                f"got {self.integrator!r}"
            )
        if self.sliding_friction not in SLIDING_FRICTION:
            raise ParameterError(
                "[plant.mujoco] sliding_friction must be coulomb or mujoco, got "
                f"{self.sliding_friction!r}"
            )
        if self.cone not in CONES:
            raise ParameterError(
                f"[plant.mujoco] cone must be elliptic or pyramidal, got {self.cone!r}"
            )
        if self.iterations < 1 or self.noslip_iterations < 0:
            raise ParameterError("[plant.mujoco] iterations >= 1 and noslip_iterations >= 0")
        if self.solref is not None and (len(self.solref) != 2 or self.solref[0] <= 0):
            raise ParameterError("[plant.mujoco] solref must be (timeconst > 0, dampratio)")
        if len(self.solimp) != 5 or not 0 < self.solimp[0] <= self.solimp[1] < 1:
            raise ParameterError(
                "[plant.mujoco] solimp must be (dmin, dmax, width, midpoint, power) with "
                "0 < dmin <= dmax < 1"
            )

    @classmethod
    def from_table(cls, table: Mapping[str, Any]) -> MujocoSettings:
        """Settings from a ``[plant.mujoco]`` table (keys: the field names; lists for tuples)."""
        fields = [f.name for f in dataclasses.fields(cls)]
        for key in table:
            if key not in fields:
                raise ParameterError(
                    f"[plant.mujoco] unknown key {key!r}; keys: {', '.join(fields)}"
                    f"{did_you_mean(key, fields)}"
                )
        values = dict(table)
        for key in ("solref", "solimp"):
            if isinstance(values.get(key), list):
                values[key] = tuple(float(v) for v in values[key])
        for key in ("iterations", "noslip_iterations"):
            if key in values and (
                isinstance(values[key], bool) or not isinstance(values[key], int)
            ):
                raise ParameterError(f"[plant.mujoco] {key} must be an integer")
        if "joint_limits" in values and not isinstance(values["joint_limits"], bool):
            raise ParameterError("[plant.mujoco] joint_limits must be true or false")
        return cls(**values)

    @property
    def contact_solref(self) -> tuple[float, float]:
        return self.solref if self.solref is not None else (2.0 * self.timestep, 1.0)


# --------------------------------------------------------------------------- the model


def _urdf_for_mujoco(path: Path) -> str:
    """The URDF without visuals and mesh collision geoms (no file is opened by MuJoCo)."""
    from lxml import etree

    root = urdf_root(path)
    for element in list(root):
        if element.tag not in ("link", "joint", "material"):
            root.remove(element)  # transmissions, gazebo and mujoco extensions
    for link in root.iter("link"):
        for item in list(link):
            if item.tag == "visual" or (
                item.tag == "collision" and item.find("geometry/mesh") is not None
            ):
                link.remove(item)
    return str(etree.tostring(root, encoding="unicode"))


def _quat_axis(axis: np.ndarray, angle: float) -> np.ndarray:
    axis = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    return np.array([math.cos(angle / 2), *(math.sin(angle / 2) * axis)])


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ]
    )


def _quat_rot(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    w, x, y, z = q / np.linalg.norm(q)
    R = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )
    return np.asarray(R @ v)


def contact_stiffness(
    names: Sequence[str],
    declared: Sequence[Sequence[float]] | None = None,
    stiffness: Mapping[str, float] | None = None,
    robot_name: str = "the robot",
) -> dict[str, float]:
    """Each ground contact's stiffness relative to the default contact's (1): name ->
    stiffness for every name of ``names`` (the wheels and supports, in the plant's order,
    the declared supports last).

    ``declared``: ``[robot] supports``, a third entry of a point its support's stiffness;
    ``stiffness``: ``[robot] contact_stiffness``, stiffness by contact name (``wheel_right``,
    ``support_0``, ..., as ``mmctrl inspect`` prints them), for the URDF's supports and the
    wheels. Each within :data:`mmctrl._ranges.CONTACT_STIFFNESS`, the stiffest at most
    :data:`mmctrl._ranges.CONTACT_RATIO` times the softest (the default 1 counted: the
    chassis's and any contact not named); a support given both ways, or a name that is not
    a contact, is a one-line :class:`ParameterError`. ``robot_name``: the robot the
    errors name."""
    out = {name: 1.0 for name in names}
    supports = [n for n in names if n.startswith("support_")]
    given: dict[str, tuple[str, Any]] = {}
    points = list(declared or [])
    for i, point in enumerate(points):
        if len(point) > 2:
            name = supports[len(supports) - len(points) + i]
            given[name] = (f"[robot] supports[{i}][2] (the stiffness of {name})", point[2])
    for name, value in (stiffness or {}).items():
        if name not in out:
            raise ParameterError(
                f"[robot] contact_stiffness.{name}: not a ground contact of {robot_name} on "
                f"the MuJoCo plant; its contacts: {', '.join(names)}{did_you_mean(name, names)}"
            )
        if name in given:
            raise ParameterError(
                f"[robot] contact_stiffness.{name}: the stiffness of {name} is given twice, "
                f"here and as {given[name][0]}"
            )
        given[name] = (f"[robot] contact_stiffness.{name}", value)
    for name, (where, value) in given.items():
        problem = CONTACT_STIFFNESS.problem(value)
        if problem is not None:
            raise ParameterError(f"{where}: {problem}")
        out[name] = float(value)
    pool = {**out, "the default contact": 1.0}  # the chassis and any contact not named
    hard, soft = max(pool, key=pool.__getitem__), min(pool, key=pool.__getitem__)
    if pool[hard] > CONTACT_RATIO * pool[soft]:
        raise ParameterError(
            f"[robot] contact_stiffness: {hard} ({pool[hard]:g}) is more than "
            f"{CONTACT_RATIO:g} times as stiff as {soft} ({pool[soft]:g}): the softer would "
            "sink that many times deeper"
        )
    return out


def contact_names(robot: Robot, declared: Sequence[Sequence[float]] | None = None) -> list[str]:
    """The names of the plant's wheel and support contacts, in its order (``wheel_right``,
    ``wheel_left``, ``support_0``, ...: :func:`support_points` with ``declared``), without
    building the model. ``robot``: the robot; ``declared``: ``[robot] supports``."""
    count = len(support_points(robot, declared))
    return ["wheel_right", "wheel_left", *(f"support_{k}" for k in range(count))]


def build_spec(
    robot: Robot,
    settings: MujocoSettings | None = None,
    supports: Sequence[Sequence[float]] | None = None,
) -> Any:
    """The ``mujoco.MjSpec`` of ``robot`` with the contact and solver ``settings`` (default
    :class:`MujocoSettings`) and the declared ``supports`` (:func:`support_points`); see the
    module docstring for what is built."""
    mujoco = _mujoco()
    settings = settings or MujocoSettings()
    if robot.source is None:
        raise RobotDescriptionError(f"{robot.name}: the MuJoCo plant needs the robot's URDF")
    spec = mujoco.MjSpec.from_string(_urdf_for_mujoco(robot.source))
    compiler = spec.compiler
    compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
    compiler.balanceinertia = False
    compiler.boundmass = 0.0
    compiler.boundinertia = 0.0
    compiler.fusestatic = True
    compiler.discardvisual = True

    option = spec.option
    option.timestep = settings.timestep
    option.integrator = {
        "RK4": mujoco.mjtIntegrator.mjINT_RK4,
        "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
        "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
        "Euler": mujoco.mjtIntegrator.mjINT_EULER,
    }[settings.integrator]
    option.cone = (
        mujoco.mjtCone.mjCONE_ELLIPTIC
        if settings.cone == "elliptic"
        else mujoco.mjtCone.mjCONE_PYRAMIDAL
    )
    option.tolerance = settings.tolerance
    option.iterations = settings.iterations
    option.noslip_iterations = settings.noslip_iterations
    option.impratio = settings.impratio
    option.gravity = np.asarray(robot.model.gravity.linear, dtype=float)

    kept = {str(robot.model.names[j]) for j in range(2, robot.model.njoints)}
    for joint in list(spec.joints):
        if joint.name not in kept:
            _fix_joint(spec, joint, robot.locked.get(joint.name, 0.0))
            continue
        joint.damping = np.zeros_like(np.asarray(joint.damping))
        joint.frictionloss = 0.0
        joint.armature = 0.0
        joint.stiffness = np.zeros_like(np.asarray(joint.stiffness))
        joint.actfrclimited = mujoco.mjtLimited.mjLIMITED_FALSE
        if not settings.joint_limits:
            joint.limited = mujoco.mjtLimited.mjLIMITED_FALSE
        else:
            joint.solref_limit = list(settings.contact_solref)
            joint.solimp_limit = list(settings.solimp)
    for equality in list(spec.equalities):
        spec.delete(equality)

    repaired = {repair.link: repair.repaired for repair in robot.inertia_repairs}
    if settings.wheel_mass > 0:
        _give_wheels_mass(spec, robot, settings.wheel_mass)
    for body in spec.bodies:
        if body.name == "world":
            continue
        if body.name in repaired:
            ixx, ixy, ixz, iyy, iyz, izz = (float(v) for v in repaired[body.name])
            body.fullinertia = [ixx, iyy, izz, ixy, ixz, iyz]
            body.explicitinertial = True
            full = np.array(body.fullinertia, dtype=float)
            full[:3] += _INERTIA_FLOOR  # the nearest valid inertia may be singular
            body.fullinertia = full
        if body.joints and body.mass <= 0:
            # a massless moving link (the base robot's wheels): MuJoCo refuses it
            body.mass = MASSLESS_LINK_FLOOR
            body.inertia = [MASSLESS_LINK_FLOOR] * 3
            body.ipos = [0.0, 0.0, 0.0]
            body.iquat = [1.0, 0.0, 0.0, 0.0]
            body.explicitinertial = True
        for geom in body.geoms:
            geom.contype = 0
            geom.conaffinity = 0
            geom.mass = 0.0

    roots = [b for b in spec.worldbody.bodies]
    if len(roots) != 1:  # pragma: no cover - a URDF has one root link
        raise RobotDescriptionError(f"{robot.name}: the URDF has {len(roots)} root links")
    base = roots[0]
    if base.name != root_link(robot):  # pragma: no cover - both read the same file
        raise RobotDescriptionError(
            f"{robot.name}: MuJoCo's root body {base.name!r} is not the URDF's root link"
        )
    offset = link_offset(robot)  # P0 in the root link frame
    base.pos = -offset
    base.quat = [1.0, 0.0, 0.0, 0.0]
    base.add_freejoint(name=_PREFIX + "root")

    solref = list(settings.contact_solref)
    solimp = list(settings.solimp)
    spec.worldbody.add_geom(
        name=_PREFIX + "ground",
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[0.0, 0.0, 1.0],
        contype=0,
        conaffinity=0,
    )

    def pair(name: str, geom: str, condim: int, mu: float) -> None:
        p = spec.add_pair()
        p.name = _PREFIX + "pair_" + name
        p.geomname1 = _PREFIX + "ground"
        p.geomname2 = geom
        p.condim = condim
        p.friction = [mu, mu, 0.0, 0.0, 0.0]
        p.solref = solref
        p.solimp = solimp
        p.margin = 0.0
        p.gap = 0.0

    for side, wheel in (("right", robot.right_wheel), ("left", robot.left_wheel)):
        body = _body_of_joint(spec, wheel.joint)
        name = f"{_PREFIX}wheel_{side}"
        body.add_geom(
            name=name,
            type=mujoco.mjtGeom.mjGEOM_SPHERE,
            size=[robot.radius, 0.0, 0.0],
            contype=0,
            conaffinity=0,
            mass=0.0,
        )
        pair(f"wheel_{side}", name, 3, settings.wheel_friction)
    for k, (centre, radius) in enumerate(support_points(robot, supports)):
        name = f"{_PREFIX}support_{k}"
        base.add_geom(
            name=name,
            type=mujoco.mjtGeom.mjGEOM_SPHERE,
            size=[radius, 0.0, 0.0],
            pos=centre + offset,
            contype=0,
            conaffinity=0,
            mass=0.0,
        )
        pair(f"support_{k}", name, 1, 0.0)
    kinds = {
        "box": mujoco.mjtGeom.mjGEOM_BOX,
        "sphere": mujoco.mjtGeom.mjGEOM_SPHERE,
        "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER,
    }
    for k, (kind, centre, half) in enumerate(root_primitives(robot)):
        if centre[2] - half[2] <= 1e-3:  # touches the ground at rest: not a chassis contact
            continue
        size = [half[0], half[1], half[2]] if kind == "box" else [half[0], half[2], 0.0]
        name = f"{_PREFIX}chassis_{k}"
        base.add_geom(
            name=name,
            type=kinds[kind],
            size=size,
            pos=centre + offset,
            contype=0,
            conaffinity=0,
            mass=0.0,
        )
        pair(f"chassis_{k}", name, 3, 1.0)

    for name in robot.tau_names:
        actuator = spec.add_actuator()
        actuator.name = _PREFIX + "motor_" + name
        actuator.target = name
        actuator.trntype = mujoco.mjtTrn.mjTRN_JOINT
        actuator.set_to_motor()
        actuator.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
        actuator.forcelimited = mujoco.mjtLimited.mjLIMITED_FALSE
    return spec


def check_wheel_mass(robot: Robot, wheel_mass: float) -> None:
    """Refuse ``wheel_mass > 0`` (:class:`MujocoSettings`) for a robot whose URDF gives a
    driving wheel a mass: the setting is for massless wheels only.

    ``robot``: the robot; ``wheel_mass``: the setting [kg].
    """
    if wheel_mass <= 0:
        return
    model = robot.model
    for wheel in (robot.right_wheel, robot.left_wheel):
        mass = float(model.inertias[model.getJointId(wheel.joint)].mass)
        if mass > 0:
            raise ParameterError(
                f"[plant.mujoco] wheel_mass: the URDF of {robot.name} gives the wheel of "
                f"{wheel.joint} {mass:g} kg; wheel_mass is for massless wheels only (leave "
                "it 0)"
            )


def _give_wheels_mass(spec: Any, robot: Robot, mass: float) -> None:
    """Each driving wheel a thin uniform disc of ``mass`` and the wheel radius r, centred on
    its joint: ``I = m r^2 / 4 (E + a a^T)`` (``m r^2 / 2`` about the axle ``a``). Refused
    for a wheel the URDF gives a mass (``wheel_mass`` is for massless wheels only)."""
    check_wheel_mass(robot, mass)
    for wheel in (robot.right_wheel, robot.left_wheel):
        body = _body_of_joint(spec, wheel.joint)
        joint = next(j for j in body.joints if j.name == wheel.joint)
        axis = np.asarray(joint.axis, dtype=float)
        axis = axis / np.linalg.norm(axis)
        inertia = 0.25 * mass * robot.radius**2 * (np.eye(3) + np.outer(axis, axis))
        body.mass = mass
        body.ipos = np.asarray(joint.pos, dtype=float)
        body.fullinertia = [
            inertia[0, 0],
            inertia[1, 1],
            inertia[2, 2],
            inertia[0, 1],
            inertia[0, 2],
            inertia[1, 2],
        ]
        body.explicitinertial = True


def _body_of_joint(spec: Any, name: str) -> Any:
    for body in spec.bodies:
        if any(j.name == name for j in body.joints):
            return body
    raise RobotDescriptionError(f"no body moved by joint {name!r} in the MuJoCo model")


def _fix_joint(spec: Any, joint: Any, value: float) -> None:
    """Remove a 1-DoF joint, turning (or shifting) its body by the lock ``value``."""
    mujoco = _mujoco()
    body = joint.parent
    axis = np.asarray(joint.axis, dtype=float)
    quat = np.asarray(body.quat, dtype=float)
    pos = np.asarray(body.pos, dtype=float)
    if joint.type == mujoco.mjtJoint.mjJNT_HINGE:
        turn = _quat_axis(axis, value)
        anchor = np.asarray(joint.pos, dtype=float)
        body.pos = pos + _quat_rot(quat, anchor - _quat_rot(turn, anchor))
        body.quat = _quat_mul(quat, turn)
    elif joint.type == mujoco.mjtJoint.mjJNT_SLIDE:
        body.pos = pos + _quat_rot(quat, axis / np.linalg.norm(axis) * value)
    spec.delete(joint)


def build_model(
    robot: Robot,
    settings: MujocoSettings | None = None,
    supports: Sequence[Sequence[float]] | None = None,
) -> Any:
    """The compiled ``mujoco.MjModel`` of :func:`build_spec` for ``robot``, ``settings`` and
    ``supports``."""
    spec = build_spec(robot, settings, supports)
    try:
        return spec.compile()
    except ValueError as exc:
        raise RobotDescriptionError(
            f"{robot.name}: MuJoCo cannot compile the model ({str(exc).splitlines()[0]})"
        ) from None


# --------------------------------------------------------------------------- the plant


class MujocoPlant(EventSchedule):
    """The robot under MuJoCo contact physics, in mmctrl's coordinates: a
    :class:`~mmctrl.plants.reduced.Plant` that :func:`mmctrl.sim.simulate.simulate` drives like the
    reduced plant.

    ``events`` (:class:`~mmctrl.plants.reduced.UncertaintyEvent`) are the run's schedule (applied by
    :meth:`advance_to`, as model edits); ``settings`` the contact and solver settings
    (:class:`MujocoSettings`, ``[plant.mujoco]``); ``path`` the kernel path of the actuator
    and sensor models the simulator runs around this plant (:mod:`mmctrl.kernels.family`;
    the plant itself is MuJoCo's); ``max_steps`` the most MuJoCo steps per control period
    (:func:`mmctrl.limits.check_mujoco_steps`, checked before any step). :meth:`advance`
    returns the status of the plant protocol
    (``OK``, ``STATE_NONFINITE``, ``STATE_BEYOND_BOUNDS``) or ``STATE_TIPPED`` when the
    base tipped over (:meth:`validity`). Not thread-safe (one per thread).

    The model and its checks: docs/plants.md. State mapping (docs/model.md section 2.1,
    docs/plants.md section 3): ``x, y`` is P0, the free joint's position
    shifted by the root link's offset; ``th`` the heading of the base's x axis, unwrapped
    across steps; ``v`` the world velocity of P0 along the heading, ``omega`` the base's
    body-frame z rate; wheel angles and arm coordinates and rates from their joints.
    """

    def __init__(
        self,
        robot: Robot,
        events: Sequence[UncertaintyEvent] = (),
        *,
        settings: MujocoSettings | None = None,
        path: str | None = None,
        supports: Sequence[Sequence[float]] | None = None,
        stiffness: Mapping[str, float] | None = None,
        max_steps: int = MAX_MUJOCO_STEPS,
    ) -> None:
        #: the most MuJoCo steps per control period (mmctrl.limits.check_mujoco_steps)
        self.max_steps = int(max_steps)
        mujoco = _mujoco()
        self._mj = mujoco
        self.robot = robot
        #: the kernel path of the actuator and sensor models around this plant
        self.path: str = resolve_path(path, "MujocoPlant")
        self.settings = settings or MujocoSettings()
        self.events = tuple(sorted(events, key=lambda e: e.time))
        for event in self.events:
            check_event(robot, event)
        self.model = build_model(robot, self.settings, supports)
        self.data = mujoco.MjData(self.model)
        # mj_setConst uses the MjData it is given as scratch and leaves it at qpos0 (MuJoCo
        # 4.1): it gets its own, so recomputing the constants never moves the live state
        self._scratch = mujoco.MjData(self.model)
        self._nominal = {
            name: np.array(getattr(self.model, name))
            for name in ("body_mass", "body_ipos", "body_iquat", "body_inertia")
        }
        m = self.model
        self._offset = link_offset(robot)
        free = m.joint(_PREFIX + "root")
        self._base = int(free.bodyid[0])
        self._free_q = int(m.jnt_qposadr[free.id])
        self._free_v = int(m.jnt_dofadr[free.id])
        pmodel = robot.model
        # coords index -> (qpos address, dof address) for every joint after the root
        self._joints = []
        for j in range(2, pmodel.njoints):
            jid = m.joint(str(pmodel.names[j])).id
            self._joints.append(
                (int(pmodel.joints[j].idx_v), int(m.jnt_qposadr[jid]), int(m.jnt_dofadr[jid]))
            )
        self._arm_dofs = np.array(
            [int(m.jnt_dofadr[m.joint(name).id]) for name in robot.arm_joints], dtype=int
        )
        self._S = selection_matrix(robot)
        Bbar = self._S.T @ input_matrix(robot)
        self._Bbar_inv = np.linalg.inv(Bbar)
        self._tau_dofs = np.array(
            [int(m.jnt_dofadr[m.joint(name).id]) for name in robot.tau_names], dtype=int
        )
        geom = {name: m.geom(_PREFIX + name).id for name in ("wheel_right", "wheel_left")}
        self._wheel_geoms = (geom["wheel_right"], geom["wheel_left"])
        self._wheel_bodies = tuple(int(m.geom_bodyid[g]) for g in self._wheel_geoms)
        self._chassis = {
            i for i in range(m.ngeom) if m.geom(i).name.startswith(_PREFIX + "chassis_")
        }
        self._nv, self._n = robot.nv, robot.n
        self._coord_index = np.array([iv for iv, _, _ in self._joints], dtype=int)
        self._qpos_index = np.array([iq for _, iq, _ in self._joints], dtype=int)
        kinds = mujoco.mjtWarning
        self._warnings = self.data.warning.number  # a live view of the warning counters
        self._unstable_kinds = [
            (int(kinds.mjWARN_BADQACC), "acceleration"),
            (int(kinds.mjWARN_BADQVEL), "velocity"),
            (int(kinds.mjWARN_BADQPOS), "position"),
        ]
        self._unstable = [kind for kind, _ in self._unstable_kinds]
        self._unstable_counts = [0, 0, 0]  # MuJoCo's counts of them after the last step
        # the driving wheels carry only MASSLESS_LINK_FLOOR (the likely cause of a blow-up)
        wheel_mass = [float(m.body_mass[body]) for body in self._wheel_bodies]
        self._floored_wheels = max(wheel_mass) <= MASSLESS_LINK_FLOOR
        self._period = (math.nan, 0)  # (dt, MuJoCo steps) of the last advance
        tip = self.settings.tip_angle
        self._tip_angle = math.inf if tip is None else float(tip)
        # the state read (mmctrl.kernels.mujoco; the numpy path has no formula of its own)
        kernel_path = "interpreted" if self.path == "numpy" else self.path
        self._read = MUJOCO_KERNELS.kernels(kernel_path).read_state
        self._out = np.zeros(MUJOCO_OUT)
        d = self.data  # MjData's buffers, fixed for its life
        self._qpos_view, self._qvel_view, self._cvel = d.qpos, d.qvel, d.cvel
        self._geom_xpos, self._subtree_com = d.geom_xpos, d.subtree_com
        self._wheel_refs = np.array(
            [
                [body, geom, int(m.body_rootid[body])]
                for body, geom in zip(self._wheel_bodies, self._wheel_geoms)
            ],
            dtype=int,
        ).ravel()
        if self._coord_index.tolist() != list(range(3, robot.nv)):  # pragma: no cover
            raise RobotDescriptionError(f"{robot.name}: joint coordinates out of order")
        self._held = False  # event friction or disturbance to apply
        self._applied_force = False  # qfrc_applied holds something
        # the state views of the protocol (updated in place by reset and advance)
        self._coords = np.zeros(robot.nv)
        self._eta = np.zeros(robot.n)
        self._speeds = np.zeros(robot.n)  # the tau joints' own velocities (joint_speeds)
        # Coulomb friction of sliding wheels (settings.sliding_friction)
        self._coulomb = self.settings.sliding_friction == "coulomb"
        self._wheel_pairs = [m.pair(f"{_PREFIX}pair_wheel_{side}").id for side in ("right", "left")]
        ground = m.geom(_PREFIX + "ground").id
        self._pair_geoms = [
            int(m.pair_geom2[i] if m.pair_geom1[i] == ground else m.pair_geom1[i])
            for i in range(m.npair)
        ]
        names = [m.geom(g).name.removeprefix(_PREFIX) for g in self._pair_geoms]
        contacts = [n for n in names if not n.startswith("chassis_")]
        #: each wheel's and support's stiffness relative to the default contact's
        #: (:func:`contact_stiffness`; the chassis 1)
        self.stiffness = contact_stiffness(contacts, supports, stiffness, robot.name)
        if self.settings.solref is not None and any(v != 1.0 for v in self.stiffness.values()):
            raise ParameterError(
                "[robot] contact_stiffness needs [plant.mujoco] solref unset: one solref "
                "for every pair gives MuJoCo's own stiffness to each"
            )
        self._pair_stiffness = [self.stiffness.get(n, 1.0) for n in names]
        self._sliding = [False, False]
        self._slip_dir = np.zeros((2, 2))  # the last slip direction of each sliding wheel
        self._vel6, self._force6 = np.zeros(6), np.zeros(6)
        self._point3, self._force3, self._torque3 = np.zeros(3), np.zeros(3), np.zeros(3)
        #: the sliding wheels' Coulomb forces of the last step (generalized, MuJoCo's nv)
        self._friction_qfrc = np.zeros(m.nv)
        self._jacp = np.zeros((3, m.nv))
        self._weight = float(np.sum(m.body_mass)) * float(np.linalg.norm(m.opt.gravity))
        self._q = np.zeros(robot.nq)
        self._theta = 0.0
        self._bounds = (math.inf, math.inf)
        self._validity: dict[str, float] = {}
        self._tip_edge = ""
        #: why the last :meth:`advance` did not return ``OK`` (``""`` if it did)
        self.problem = ""
        self._polygon = np.zeros((0, 3))  # support polygon corners, root body frame
        self._polygon_names: list[str] = []
        self._corners: list[tuple[float, ...]] = []
        self.reset(robot.neutral_coordinates(), np.zeros(robot.n))
        self._polygon, self._polygon_names = self._support_polygon()
        self._corners = [tuple(c) for c in self._polygon.tolist()]
        self._update()

    # ------------------------------------------------------------ coordinates
    def velocity_map(self, theta: float) -> np.ndarray:
        """``T`` (MuJoCo nv x n): ``qvel = T eta`` for the level base at heading ``theta``.

        The free joint's linear velocity is that of the root link's origin in the world,
        its angular velocity in the body frame: ``v_o = v (cos th, sin th, 0) - omega z x
        R(th) g``, ``w = (0, 0, omega)``, with ``g`` P0 in the root link frame; the wheel and
        arm rows are those of ``S`` (:func:`mmctrl.model.dynamics.selection_matrix`).
        """
        m = self.model
        T = np.zeros((m.nv, self.robot.n))
        c, s = math.cos(theta), math.sin(theta)
        gx, gy = self._offset[0], self._offset[1]
        rgx, rgy = c * gx - s * gy, s * gx + c * gy
        i = self._free_v
        T[i, 0], T[i + 1, 0] = c, s
        T[i, 1], T[i + 1, 1] = rgy, -rgx  # -omega z x (R g) = omega (R g_y, -R g_x)
        T[i + 5, 1] = 1.0
        for iv, _, dof in self._joints:
            T[dof] = self._S[iv]
        return T

    def _set_pose(self, coords: np.ndarray, z: float, roll: float, pitch: float) -> None:
        d = self.data
        quat = _quat_zyx(float(coords[2]), pitch, roll)
        p0 = np.array([coords[0], coords[1], 0.0])
        origin = p0 - _quat_rot(quat, self._offset)
        origin[2] += z
        i = self._free_q
        d.qpos[i : i + 3] = origin
        d.qpos[i + 3 : i + 7] = quat
        for iv, iq, _ in self._joints:
            d.qpos[iq] = coords[iv]

    def _attitude(self) -> tuple[float, float, float]:
        """``(yaw, pitch, roll)`` [rad] of the base (ZYX), yaw in (-pi, pi]."""
        q = self.data.qpos[self._free_q + 3 : self._free_q + 7]
        w, x, y, z = q / math.sqrt(float(q @ q))
        yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
        pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
        roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
        return yaw, pitch, roll

    # --------------------------------------------------------------- protocol
    def configure(
        self, *, substeps: int = 1, bounds: tuple[float, float] = (math.inf, math.inf)
    ) -> None:
        """The ``bounds`` ``(position, velocity)`` of :meth:`advance`'s status (``|x|, |y|
        <= position``, ``|eta| <= velocity``). ``substeps`` is not used: MuJoCo integrates
        with its own ``settings.timestep`` (a control period is a whole number of them)."""
        self._bounds = (float(bounds[0]), float(bounds[1]))

    def reset(self, coords0: np.ndarray | None = None, eta0: np.ndarray | None = None) -> None:
        """Nominal parameters, no event applied; with ``coords0`` (and ``eta0``, zero by
        default) also the state.

        The base first settles on its contacts for ``settle_time`` with the planar pose,
        the joints and all velocities held and gravity compensated at the joints, then
        ``eta0`` is set and the time is 0.
        """
        robot, m, d = self.robot, self.model, self.data
        for name, value in self._nominal.items():
            getattr(m, name)[:] = value
        self.friction = np.zeros(robot.n)
        self.disturbance = np.zeros(robot.n)
        self._stick_all()
        self._held = False
        self._applied = 0
        self.problem = ""
        if coords0 is None:
            self._set_const()
            self._count_unstable()
            return
        coords0 = np.array(coords0, dtype=float).ravel()
        eta0 = np.zeros(robot.n) if eta0 is None else np.array(eta0, dtype=float).ravel()
        if coords0.shape != (robot.nv,) or eta0.shape != (robot.n,):
            raise DimensionError(
                f"initial state of {robot.name}: coords need {robot.nv} entries "
                f"({', '.join(robot.coordinate_names)}), eta {robot.n}; got "
                f"{coords0.size} and {eta0.size}"
            )
        self._set_const()
        self._mj.mj_resetData(m, d)
        self._theta = float(coords0[2])
        self._set_pose(coords0, 0.0, 0.0, 0.0)
        h = m.opt.timestep  # the settle's steps bounded (dt = h: no period checked here)
        check_mujoco_steps(dt=h, timestep=h, settle_time=self.settings.settle_time)
        steps = int(round(self.settings.settle_time / h))
        free = self._free_v
        for _ in range(steps):
            d.qvel[:] = 0.0
            self._mj.mj_forward(m, d)
            d.qfrc_applied[:] = d.qfrc_bias
            d.qfrc_applied[free : free + 6] = 0.0
            self._mj.mj_step(m, d)
            _, pitch, roll = self._attitude()
            z = float(d.qpos[self._free_q + 2]) - self._nominal_height(pitch, roll)
            self._set_pose(coords0, z, roll, pitch)
        d.qfrc_applied[:] = 0.0
        self._applied_force = False
        d.qvel[:] = self.velocity_map(self._theta) @ eta0
        d.qacc_warmstart[:] = 0.0
        d.time = 0.0
        d.ctrl[:] = 0.0
        self._mj.mj_forward(m, d)
        self._count_unstable()
        self._update()

    def _nominal_height(self, pitch: float, roll: float) -> float:
        """Height of the root link origin above the ground with P0 on it at this attitude."""
        quat = _quat_zyx(0.0, pitch, roll)
        return float(-_quat_rot(quat, self._offset)[2])

    def advance(self, tau: np.ndarray, dt: float, generalized: np.ndarray | None = None) -> int:
        """Integrate over ``dt`` [s] (a whole number of timesteps) with ``tau`` held; return
        the status (``OK``, ``STATE_NONFINITE``, ``STATE_BEYOND_BOUNDS``, ``STATE_TIPPED``;
        :attr:`problem` says why when not ``OK``).

        ``tau`` is in ``robot.tau_names`` order. The event friction ``Fbar = f * eta`` (at
        the start of the period) and disturbance ``taubar_d`` are held over the period, as
        is ``generalized`` (an extra reduced generalized force, entering as ``+`` on the
        right of ``Mbar etadot = Bbar tau - ...``). Reduced forces ``f`` act in joint space as
        the equivalent motor torques ``Bbar^-1 f``, which the no-slip reduction maps back
        to ``f`` exactly. A non-finite or huge state or acceleration, after which MuJoCo
        resets its state silently, is ``STATE_NONFINITE``.
        """
        m, d = self.model, self.data
        if dt != self._period[0]:
            check_mujoco_steps(
                dt=dt,
                timestep=m.opt.timestep,
                settle_time=self.settings.settle_time,
                max_steps=self.max_steps,
            )
            steps = int(round(dt / m.opt.timestep))
            if steps < 1 or abs(steps * m.opt.timestep - dt) > 1e-9 * max(dt, 1.0):
                raise ParameterError(
                    f"dt = {dt:g} s must be a whole number of MuJoCo timesteps "
                    f"({m.opt.timestep:g} s)"
                )
            self._period = (dt, steps)
        steps = self._period[1]
        d.ctrl[:] = tau
        if self._held or generalized is not None:
            force = -self.disturbance
            if np.any(self.friction):
                force = force - self.friction * self._eta
            if generalized is not None:
                force = force + np.asarray(generalized, dtype=float)
            d.qfrc_applied[self._tau_dofs] = self._Bbar_inv @ force
        elif self._applied_force:
            d.qfrc_applied[:] = 0.0
        self._applied_force = self._held or generalized is not None
        start = float(d.time)
        if self._coulomb and (
            self._sliding[0]
            or self._sliding[1]
            or self._out[5] > SLIDE_SPEED
            or self._out[6] > SLIDE_SPEED
        ):
            self._step_sliding(steps)
        else:
            self._mj.mj_step(m, d, steps)
        now = self._warnings.tolist()
        before = self._unstable_counts
        if [now[kind] for kind in self._unstable] != before:
            self._unstable_counts = [now[kind] for kind in self._unstable]
            self.problem = self._instability(start, dt, before)
            self._coords[:] = np.nan
            self._eta[:] = np.nan
            self._speeds[:] = np.nan
            return STATE_NONFINITE
        return self._update()

    def _support_polygon(self) -> tuple[np.ndarray, list[str]]:
        """The corners of the support polygon, counter-clockwise: the centres of the wheel
        and support spheres (their contact points lie straight below them whatever the
        tilt) in the root body frame, those on the convex hull of their ground projections
        at the level rest state; and their names (``wheel_right``, ``support_0``, ...)."""
        m, d = self.model, self.data
        names = ["wheel_right", "wheel_left"] + [
            m.geom(i).name.removeprefix(_PREFIX)
            for i in range(m.ngeom)
            if m.geom(i).name.startswith(_PREFIX + "support_")
        ]
        R = np.array(d.xmat[self._base]).reshape(3, 3)
        origin = np.array(d.xpos[self._base])
        local = [R.T @ (np.array(d.geom_xpos[m.geom(_PREFIX + n).id]) - origin) for n in names]
        from scipy.spatial import ConvexHull  # 2-D: corners counter-clockwise

        order = ConvexHull(np.array([c[:2] for c in local])).vertices.tolist()
        return np.array([local[i] for i in order]), [names[i] for i in order]

    def support_margin(self) -> tuple[float, str]:
        """The signed horizontal distance [m] of the robot's centre of mass from the edge of
        the support polygon it is nearest (> 0 inside, < 0 outside: statically it tips
        over that edge), and the edge (``"support_1-wheel_left"``), for the current state.

        The polygon's corners are the wheel and support spheres' contact points (below
        their centres), moved with the base; the centre of mass is MuJoCo's of the whole
        robot (``subtree_com`` of the root body)."""
        d = self.data
        b = self._base
        x = d.xmat[b].tolist()  # Python floats: a few microseconds for the whole loop
        o = d.xpos[b].tolist()
        px, py, _ = d.subtree_com[b].tolist()
        corners = self._corners
        k = len(corners)
        if k < 3:  # the first reset, before the polygon is known
            return math.inf, ""
        pts = [
            (o[0] + x[0] * cx + x[1] * cy + x[2] * cz, o[1] + x[3] * cx + x[4] * cy + x[5] * cz)
            for cx, cy, cz in corners
        ]
        best, edge = math.inf, 0
        for i in range(k):
            ax, ay = pts[i]
            bx, by = pts[(i + 1) % k]
            ex, ey = bx - ax, by - ay
            dist = (ex * (py - ay) - ey * (px - ax)) / math.hypot(ex, ey)
            if dist < best:
                best, edge = dist, i
        names = self._polygon_names
        return best, f"{names[edge]}-{names[(edge + 1) % k]}"

    def contact_loads(self) -> dict[str, float]:
        """The ground's normal force [N] on each wheel and support (``wheel_right``,
        ``wheel_left``, ``support_0``, ...; 0 off the ground) in the current state, and on
        the chassis (``chassis``, all its geoms together), from MuJoCo's contact forces
        (``mj_forward`` on the state: its accelerations and contacts are recomputed), with
        the sliding wheels' Coulomb forces of the last step applied."""
        m, d, mj = self.model, self.data, self._mj
        held = d.qfrc_applied.copy()
        d.qfrc_applied[:] += self._friction_qfrc
        mj.mj_forward(m, d)
        d.qfrc_applied[:] = held
        names = {g: m.geom(g).name.removeprefix(_PREFIX) for g in self._pair_geoms}
        out = {n: 0.0 for n in names.values() if not n.startswith("chassis_")}
        out["chassis"] = 0.0
        for i in range(d.ncon):
            contact = d.contact[i]
            g1, g2 = int(contact.geom1), int(contact.geom2)
            name = names.get(g2, names.get(g1))
            if name is None:  # pragma: no cover - only the explicit pairs collide
                continue
            mj.mj_contactForce(m, d, i, self._force6)
            key = "chassis" if name.startswith("chassis_") else name
            out[key] += float(self._force6[0])
        return out

    def supports(self) -> dict[str, tuple[float, float, float]]:
        """The support spheres: name -> ``(x, y, radius)`` [m], centre in P0's frame."""
        m = self.model
        out = {}
        for g in self._pair_geoms:
            name = m.geom(g).name.removeprefix(_PREFIX)
            if name.startswith("support_"):
                x, y, _ = np.asarray(m.geom_pos[g]) - self._offset
                out[name] = (float(x), float(y), float(m.geom_size[g][0]))
        return out

    def static_tip_angles(self) -> dict[str, float]:
        """The static tip-over angle [rad] about each edge of the support polygon, from the
        current state (the level rest state after :meth:`reset`): the turn of the whole
        robot about the line through the edge's two sphere centres (a sphere foot pivots
        about its centre, so both keep touching the ground) that brings the centre of mass
        into the vertical plane of that line. For a line on the ground it is ``atan(distance
        of the centre of mass's projection from the edge / its height)``."""
        d = self.data
        b = self._base
        R = np.array(d.xmat[b]).reshape(3, 3)
        o = np.array(d.xpos[b])
        com = np.array(d.subtree_com[b])
        pts = [R @ c + o for c in self._polygon]
        k = len(pts)
        up = np.array([0.0, 0.0, 1.0])
        out = {}
        for i in range(k):
            a, c = pts[i], pts[(i + 1) % k]
            u = (c - a) / np.linalg.norm(c - a)
            p = com - a
            p = p - (p @ u) * u  # from the axis to the centre of mass, across it
            n = np.cross(up, u)
            n = n / np.linalg.norm(n)  # the vertical plane's normal, towards the inside
            w = np.cross(u, n)  # in that plane, across the axis, upwards
            name = f"{self._polygon_names[i]}-{self._polygon_names[(i + 1) % k]}"
            out[name] = math.atan2(float(p @ n), float(p @ w))
        return out

    def _set_const(self) -> None:
        """``mj_setConst`` (on the scratch data), then the contacts' declared compliance.

        With ``settings.solref`` None (the default) every ground pair gets the time
        constant ``2 h sqrt(max_j (k_j w_j) / (k_i w_i))``, damping ratio 1, with ``k_i``
        its relative stiffness (:attr:`stiffness`, 1 by default) and ``w_i`` MuJoCo's
        translational inverse weight of its body at ``qpos0`` (``body_invweight0``, which
        sets the contact's regularisation ``R_i``): MuJoCo's static contact force is then
        ``f_i = K_i imp^2 p_i / ((1 - imp) w_i)`` with ``K_i`` proportional to ``k_i w_i``,
        the force-penetration law ``p -> k_i f(p)`` of one ``f`` for every contact (wheels,
        supports and chassis), the stiffest contact at MuJoCo's stiffest time constant ``2
        h``. The weight is then shared as by springs of stiffness ``k_i`` (docs/plants.md
        section 7), not by the bodies' inverse weights. Redone after every change of the
        masses (events)."""
        m = self.model
        self._mj.mj_setConst(m, self._scratch)
        if self.settings.solref is not None:
            return
        weights = [
            float(m.body_invweight0[m.geom_bodyid[g], 0]) * k
            for g, k in zip(self._pair_geoms, self._pair_stiffness)
        ]
        top = max(weights)
        h = float(m.opt.timestep)
        for i, w in enumerate(weights):
            m.pair_solref[i, 0] = 2.0 * h * math.sqrt(top / w)
            m.pair_solref[i, 1] = 1.0

    def _stick_all(self) -> None:
        """Both wheels back on MuJoCo's friction (``condim = 3``)."""
        self._friction_qfrc[:] = 0.0
        for k in range(2):
            self._sliding[k] = False
            self.model.pair_dim[self._wheel_pairs[k]] = 3

    def _slip(self, k: int) -> tuple[float, float]:
        """The ground-plane velocity [m/s] of wheel ``k``'s material at the sphere's lowest
        point (``mj_forward`` done)."""
        m, d, vel = self.model, self.data, self._vel6
        self._mj.mj_objectVelocity(m, d, self._mj.mjtObj.mjOBJ_GEOM, self._wheel_geoms[k], vel, 0)
        r = self.robot.radius
        # v + w x (0, 0, -r)
        return float(vel[3] - r * vel[1]), float(vel[4] + r * vel[0])

    def _normal_force(self, k: int) -> float:
        """Wheel ``k``'s ground normal force [N] (0 without contact; ``mj_forward`` done)."""
        m, d = self.model, self.data
        geom = self._wheel_geoms[k]
        total = 0.0
        for i in range(d.ncon):
            contact = d.contact[i]
            if int(contact.geom1) == geom or int(contact.geom2) == geom:
                self._mj.mj_contactForce(m, d, i, self._force6)
                total += float(self._force6[0])
        return total

    def _step_sliding(self, steps: int) -> None:
        """``steps`` MuJoCo steps, one at a time, with Coulomb friction on sliding wheels.

        At each step's start (``mj_forward``, with the last step's Coulomb forces): a wheel
        whose contact point slips faster than :data:`SLIDE_SPEED` slides, one that slips
        slower than :data:`STICK_SPEED` or whose slip turned by more than 90 degrees since
        the last step sticks. A sliding wheel's MuJoCo contact is frictionless (``condim =
        1``: its normal force is MuJoCo's without the convex cone's coupling to the slip)
        and the force ``-mu N s / |s|`` (``s`` the slip velocity) acts at its contact
        point, held over the step with the events' forces. ``N`` is the normal force *with*
        these friction forces applied (:meth:`_apply_coulomb`): a friction force below the
        centre of mass moves load between the contacts (an accelerating base's front
        unloads)."""
        m, d, mj = self.model, self.data, self._mj
        held = d.qfrc_applied.copy()  # the events' forces of this period
        for _ in range(steps):
            d.qfrc_applied[:] = held + self._friction_qfrc
            mj.mj_forward(m, d)
            changed = False
            slips = []
            for k in range(2):
                sx, sy = self._slip(k)
                speed = math.hypot(sx, sy)
                slips.append((sx, sy, speed))
                if self._sliding[k]:
                    back = sx * self._slip_dir[k, 0] + sy * self._slip_dir[k, 1] < 0.0
                    if speed < STICK_SPEED or back:
                        self._sliding[k] = False
                        m.pair_dim[self._wheel_pairs[k]] = 3
                        changed = True
                elif speed > SLIDE_SPEED:
                    self._sliding[k] = True
                    m.pair_dim[self._wheel_pairs[k]] = 1
                    changed = True
                if self._sliding[k]:
                    self._slip_dir[k] = (sx / speed, sy / speed)
            if changed:
                mj.mj_forward(m, d)  # the normal forces with the contacts' new friction
            self._apply_coulomb(held)
            mj.mj_step(m, d)
        d.qfrc_applied[:] = held

    def _apply_coulomb(self, held: np.ndarray) -> None:
        """``qfrc_applied = held +`` the sliding wheels' Coulomb forces ``mu N`` against
        their slip (:attr:`_slip_dir`), ``N`` their normal forces under these very forces.

        For a fixed set of contacts the normal forces are affine in the friction forces'
        magnitudes (``N = A + J N`` with the forces ``mu N``): from the normal forces of the
        state's ``mj_forward`` (done, with the forces of the last step) the plant finds
        ``J`` by one ``mj_forward`` per sliding wheel and solves for ``N`` (Newton's
        method: the fixed point ``N -> A + J N`` alone diverges where ``|J| > 1``, as on
        TIAGo, whose friction below the centre of mass unloads the wheels faster than it
        loads them), until the normal forces change by at most :data:`COULOMB_TOLERANCE`
        of the weight (:data:`COULOMB_ITERATIONS` at most; a wheel cannot pull: ``N >=
        0``). Where Newton does not settle (a wheel landing or unloading within the step,
        where it returned 2e8 N on TIAGo) ``N`` is the un-iterated one, the normal forces
        under the state's own. The forces are then capped at what stops the slip within
        the step (:meth:`_cap_coulomb`) and kept in :attr:`_friction_qfrc`."""
        mj, m, d = self._mj, self.model, self.data
        sliding = [k for k in range(2) if self._sliding[k]]
        if not sliding:
            self._friction_qfrc[:] = 0.0
            d.qfrc_applied[:] = held
            return
        tol = COULOMB_TOLERANCE * self._weight

        def normals_under(guess: np.ndarray) -> np.ndarray:
            self._coulomb_forces(guess)
            d.qfrc_applied[:] = held + self._friction_qfrc
            mj.mj_forward(m, d)
            return np.array([self._normal_force(k) for k in sliding])

        guess = np.array([self._normal_force(k) for k in sliding])
        value = normals_under(guess)
        first = value.copy()
        jac = None
        for _ in range(COULOMB_ITERATIONS):
            if float(np.max(np.abs(value - guess))) <= tol:
                break
            if jac is None:
                step = 1e-3 * self._weight
                jac = np.zeros((len(sliding), len(sliding)))
                for i in range(len(sliding)):
                    probe = guess.copy()
                    probe[i] += step
                    jac[:, i] = (normals_under(probe) - value) / step
            # N = value + J (N - guess): (I - J) N = value - J guess
            eye = np.eye(len(sliding))
            try:
                guess = np.maximum(np.linalg.solve(eye - jac, value - jac @ guess), 0.0)
            except np.linalg.LinAlgError:  # pragma: no cover - a singular load transfer
                guess = value
            value = normals_under(guess)
        converged = float(np.max(np.abs(value - guess))) <= tol
        if not converged or not np.all(np.isfinite(guess)):
            # Newton did not settle (a wheel landing or unloading within the step): the
            # normal forces under the state's own N, one fixed-point step, are what is known
            guess = np.maximum(first, 0.0)
        self._coulomb_forces(guess)
        self._cap_coulomb(held, sliding, guess)
        d.qfrc_applied[:] = held + self._friction_qfrc

    def _slip_along(self, k: int, qvel: np.ndarray) -> float:
        """Wheel ``k``'s slip [m/s] along :attr:`_slip_dir` at the generalized velocity
        ``qvel`` (the contact point's Jacobian of the state; ``mj_forward`` done)."""
        m, d = self.model, self.data
        point = self._point3
        point[:] = d.geom_xpos[self._wheel_geoms[k]]
        point[2] -= self.robot.radius
        self._mj.mj_jac(m, d, self._jacp, None, point, self._wheel_bodies[k])
        v = self._jacp[:2] @ qvel
        return float(v[0] * self._slip_dir[k, 0] + v[1] * self._slip_dir[k, 1])

    def _cap_coulomb(self, held: np.ndarray, sliding: list[int], normals: np.ndarray) -> None:
        """Scale the sliding wheels' Coulomb forces (:attr:`_friction_qfrc`) down to what
        brings their slip to zero over one step and no further: a friction force held over
        a step may stop the slip but never reverse it (an explicit Coulomb force past zero
        slip does positive work, the stick-slip instability; a landing wheel's impact load
        ``N`` of several times the weight would reverse the slip by metres per second in
        one step). The slip at the step's end is predicted to first order, ``s + h J_p
        qacc``, with and without the friction forces (``mj_forward`` each, the contacts'
        response included); the slip is affine in each force's scale."""
        m, d, mj = self.model, self.data, self._mj
        h = float(m.opt.timestep)
        parts = []
        for i in range(len(sliding)):
            self._coulomb_forces(np.where(np.arange(len(sliding)) == i, normals, 0.0))
            parts.append(self._friction_qfrc.copy())
        d.qfrc_applied[:] = held
        mj.mj_forward(m, d)
        free = [self._slip_along(k, d.qvel + h * d.qacc) for k in sliding]
        scale = np.ones(len(sliding))
        for _ in range(COULOMB_ITERATIONS):
            d.qfrc_applied[:] = held + sum(c * q for c, q in zip(scale, parts))
            mj.mj_forward(m, d)
            end = [self._slip_along(k, d.qvel + h * d.qacc) for k in sliding]
            if min(end) >= -STICK_SPEED * 1e-3:
                break
            for i, (s0, s1) in enumerate(zip(free, end)):
                if s1 < 0.0:
                    # s(c) = s0 + (s1 - s0) c / scale: zero at c = scale s0 / (s0 - s1)
                    scale[i] = scale[i] * max(s0, 0.0) / (s0 - s1) if s0 > s1 else 0.0
        self._friction_qfrc[:] = sum(c * q for c, q in zip(scale, parts))

    def _coulomb_forces(self, normals: np.ndarray) -> None:
        """:attr:`_friction_qfrc`: the generalized forces of ``-mu N s / |s|`` at the sliding
        wheels' contact points, ``normals`` their ``N`` in wheel order (``mj_forward``
        done: the contact points are the state's)."""
        m, d = self.model, self.data
        mu, r = self.settings.wheel_friction, self.robot.radius
        point, force, torque = self._point3, self._force3, self._torque3
        q = self._friction_qfrc
        q[:] = 0.0
        sliding = [k for k in range(2) if self._sliding[k]]
        for k, normal in zip(sliding, normals):
            force[0] = -mu * float(normal) * self._slip_dir[k, 0]
            force[1] = -mu * float(normal) * self._slip_dir[k, 1]
            point[:] = d.geom_xpos[self._wheel_geoms[k]]
            point[2] -= r
            self._mj.mj_applyFT(m, d, force, torque, point, self._wheel_bodies[k], q)

    def _count_unstable(self) -> None:
        """Remember MuJoCo's counts of the warnings that mean an unstable step."""
        now = self._warnings.tolist()
        self._unstable_counts = [now[kind] for kind in self._unstable]

    def _instability(self, start: float, dt: float, before: list[int]) -> str:
        """Why the step went unstable: the kind of MuJoCo warning and its joint, and the
        likely cause when the driving wheels carry only the massless-link floor."""
        m, warning = self.model, self.data.warning
        what = []
        for (kind, quantity), count in zip(self._unstable_kinds, before):
            if int(warning[kind].number) == count:
                continue
            index = int(warning[kind].lastinfo)
            if quantity == "position":
                joints = [j for j in range(m.njnt) if int(m.jnt_qposadr[j]) <= index]
                joint = max(joints, key=lambda j: int(m.jnt_qposadr[j])) if joints else -1
            else:
                joint = int(m.dof_jntid[index]) if 0 <= index < m.nv else -1
            name = m.joint(joint).name if joint >= 0 else "?"
            name = "the base's free joint" if name == _PREFIX + "root" else f"joint {name}"
            what.append(f"a non-finite or huge {quantity} at {name}")
        why = (
            f"MuJoCo's step went unstable between t = {start:g} s and {start + dt:g} s "
            f"({', '.join(what)}; MuJoCo reset its state)"
        )
        if self._floored_wheels:
            why += (
                f": the driving wheels of {self.robot.name} are massless in its URDF and "
                f"carry MuJoCo's {MASSLESS_LINK_FLOOR:g} kg floor, so a wheel that loses "
                "traction spins up without bound; give them a mass with [plant.mujoco] "
                "wheel_mass"
            )
        return why

    def _update(self) -> int:
        """Read the state into the views and the validity signals; the status of the state.

        MuJoCo's kinematics, collision and velocities of this state in four calls, then one
        kernel call (:func:`mmctrl.kernels.mujoco.read_state`; the interpreted kernel on
        the ``"numpy"`` :attr:`path`) for the state, the attitude, the bounds' maxima and
        the wheels' slips, and MuJoCo's contact list read once."""
        m, d, mj = self.model, self.data, self._mj
        mj.mj_kinematics(m, d)  # positions, contacts and velocities of this state only
        mj.mj_comPos(m, d)
        mj.mj_collision(m, d)
        mj.mj_comVel(m, d)
        coords, eta, out = self._coords, self._eta, self._out
        finite = self._read(
            self._qpos_view,
            self._qvel_view,
            self._free_q,
            self._free_v,
            self._offset,
            self._qpos_index,
            self._arm_dofs,
            self._theta,
            coords,
            eta,
            self._cvel,
            self._geom_xpos,
            self._subtree_com,
            self._wheel_refs,
            self.robot.radius,
            out,
        )
        if not finite:
            coords[:] = np.nan
            eta[:] = np.nan
            self._speeds[:] = np.nan
            self.robot.configuration(coords, out=self._q)
            self.problem = "the state is not finite"
            return STATE_NONFINITE
        np.take(self._qvel_view, self._tau_dofs, out=self._speeds)
        self.robot.configuration(coords, out=self._q)
        pitch, roll, speed, planar, self._theta, slip_right, slip_left = out.tolist()
        position, velocity = self._bounds
        if planar > position or speed > velocity:
            self.problem = "state beyond bounds"
            return STATE_BEYOND_BOUNDS
        signals = self._validity = self._signals(pitch, roll, slip_right, slip_left)
        if signals["tipped"]:
            contact = ", chassis on the ground" if signals["chassis_contact"] else ""
            margin = signals["support_margin"]
            if margin < 0.0:
                why = (
                    f"its centre of mass {-margin * 1e3:.3g} mm outside the support polygon, "
                    f"over the edge {self._tip_edge}"
                )
            else:
                why = f"the tilt beyond tip_angle {self._tip_angle:g} rad"
            self.problem = (
                f"the base tipped over ({why}; roll {roll:.3g} rad, pitch {pitch:.3g} rad{contact})"
            )
            return STATE_TIPPED
        self.problem = ""
        return OK

    @property
    def time(self) -> float:
        return float(self.data.time)

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """``(coords, eta)`` in mmctrl's coordinates: views that :meth:`reset` and
        :meth:`advance` update in place."""
        return self._coords, self._eta

    def configuration(self) -> np.ndarray:
        """The Pinocchio configuration of the current state: a view that :meth:`reset` and
        :meth:`advance` update (read-only for the caller)."""
        return self._q

    def joint_speeds(self) -> np.ndarray:
        """The actuated joints' own velocities in ``robot.tau_names`` order [rad/s or m/s],
        MuJoCo's ``qvel`` of their joints: a view that :meth:`reset` and :meth:`advance`
        update (read-only for the caller). A slipping wheel spins faster than the rolling
        constraint's rate of ``eta``; the actuators' velocity limits read these."""
        return self._speeds

    def recorder(self, log: SimulationLog, torque_bound: float) -> Recorder:
        """``record(k, tau)`` for this run: row ``k`` of ``log.coords``, ``log.eta`` and
        ``log.tau`` from the state and ``tau``; whether every torque entry is finite and
        within ``torque_bound``."""
        return python_recorder(log, self._coords, self._eta, torque_bound)

    def apply_event(self, event: UncertaintyEvent) -> None:
        """Apply an event now: inertial steps as model edits, then ``mj_setConst``.

        Added mass ``dm`` sits at the link's URDF mass centre, added inertia ``dI`` on the
        three principal moments about it (as :class:`~mmctrl.plants.reduced.TruePlant`); friction
        and disturbance accumulate and are held over each :meth:`advance`.
        """
        import pinocchio as pin

        check_event(self.robot, event)
        m, pmodel = self.model, self.robot.model
        for link in set(event.link_mass) | set(event.link_inertia):
            joint, added = added_inertia(self.robot, event, link)
            if joint == 1:
                body = self._base
                added = pin.SE3(np.eye(3), np.asarray(self._offset)).act(added)
            else:
                name = str(pmodel.names[joint])
                body = int(m.jnt_bodyid[m.joint(name).id])
            R = _quat_matrix(m.body_iquat[body])
            current = pin.Inertia(
                float(m.body_mass[body]),
                np.array(m.body_ipos[body]),
                R @ np.diag(m.body_inertia[body]) @ R.T,
            )
            total = current + added
            moments, axes = np.linalg.eigh(np.asarray(total.inertia))
            if np.linalg.det(axes) < 0:
                axes[:, 0] = -axes[:, 0]
            m.body_mass[body] = total.mass
            m.body_ipos[body] = total.lever
            m.body_inertia[body] = moments
            quat = np.empty(4)
            self._mj.mju_mat2Quat(quat, axes.ravel())
            m.body_iquat[body] = quat
        self._set_const()
        if event.friction is not None:
            self.friction = self.friction + event.friction
        if event.disturbance is not None:
            self.disturbance = self.disturbance + event.disturbance
        self._held = bool(np.any(self.friction) or np.any(self.disturbance))

    def validity(self) -> dict[str, float]:
        """Physical-validity signals of the current state (booleans as 1.0 / 0.0), computed
        by :meth:`reset` and :meth:`advance` (:data:`VALIDITY_SIGNALS`):

        * ``slip_right``, ``slip_left`` [m/s]: ground-plane speed of the wheel material at
          the sphere's lowest point (0 when rolling without slip);
        * ``lift_off_right``, ``lift_off_left``, ``lift_off``: the wheel has no ground
          contact;
        * ``roll``, ``pitch`` [rad] of the base;
        * ``support_margin`` [m]: :meth:`support_margin`, the centre of mass's horizontal
          distance inside the support polygon (negative outside);
        * ``chassis_contact``: a chassis geom of the root link touches the ground (a
          validity signal of its own: a scrape is not a tip-over);
        * ``tipped``: the centre of mass outside the support polygon (``support_margin <
          0``), or ``|roll|`` or ``|pitch|`` beyond ``settings.tip_angle`` when it is set.
        """
        return dict(self._validity)

    def _signals(
        self, pitch: float, roll: float, slip_right: float, slip_left: float
    ) -> dict[str, float]:
        """The validity signals of the current state (its attitude and slips given) with
        MuJoCo's contacts of this state (``mj_collision`` done)."""
        d = self.data
        right_geom, left_geom = self._wheel_geoms
        touching = set(d.contact.geom.ravel().tolist()) if d.ncon else set()
        right = 0.0 if right_geom in touching else 1.0
        left = 0.0 if left_geom in touching else 1.0
        chassis = 0.0 if self._chassis.isdisjoint(touching) else 1.0
        tip = self._tip_angle
        margin, self._tip_edge = self.support_margin()
        return {
            "slip_right": slip_right,
            "slip_left": slip_left,
            "lift_off_right": right,
            "lift_off_left": left,
            "lift_off": max(right, left),
            "roll": roll,
            "pitch": pitch,
            "support_margin": margin,
            "chassis_contact": chassis,
            "tipped": float(margin < 0.0 or abs(roll) > tip or abs(pitch) > tip),
        }


def _quat_zyx(yaw: float, pitch: float, roll: float) -> np.ndarray:
    q = _quat_mul(
        _quat_axis(np.array([0.0, 0.0, 1.0]), yaw), _quat_axis(np.array([0, 1.0, 0]), pitch)
    )
    return _quat_mul(q, _quat_axis(np.array([1.0, 0.0, 0.0]), roll))


def _quat_matrix(q: np.ndarray) -> np.ndarray:
    return np.column_stack([_quat_rot(np.asarray(q), e) for e in np.eye(3)])
