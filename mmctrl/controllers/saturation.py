r"""Saturation-aware adaptation for the learning controllers (NN, SMNN, HSMNN).

The paper's adaptive laws (eqs. 29-31; Fierro-Lewis's for NN) assume that the commanded
torque is applied. A real actuator clips it at its effort limit ``E``; the tracking error
then stays large for reasons no weight can change, the laws keep integrating it, and the
weights and switching gain wind up (case-a-limited: HSMNN's command passes 10^6 N m).
Two standard remedies, together (docs/controllers.md, "Saturation-aware adaptation"):

* **Auxiliary system** (He, Dong & Sun, *Adaptive neural impedance control of a robotic
  manipulator with input saturation*, IEEE Trans. SMC: Systems 46(3), 2016; Chen, Ge & Ren,
  Automatica 47(3), 2011). The controller saturates its own command,
  ``tau_s = sat_E(tau)``, and feeds the deficit ``Delta tau = tau_s - tau`` through the
  reduced model into a first-order filter in velocity units,

  .. math:: \dot\xi = -K_\xi\,\xi - \bar M_0(q)^{-1}\bar B\,\Delta\tau,\qquad \xi(0) = 0,

  (NN: ``K_xi`` per coordinate, at least the frequency of the loop ``xi`` closes with the
  output weights, :meth:`~mmctrl.controllers.nn.NN.xi_rate`), which is the part of the
  velocity error (and of ``S``) that the missing torque caused:
  ``e_s`` obeys ``e_s' = ... - Mbar^-1 Bbar tau_s``, so ``e_s - xi`` obeys the unsaturated
  error dynamics plus ``K_xi xi``. The adaptation laws are driven by ``e_s - xi`` (NN) or
  ``S - xi`` (SMNN, HSMNN) in place of ``e_s`` / ``S``; the command itself is the paper's.
* **Parameter projection** onto balls (Ioannou & Sun, *Robust Adaptive Control*, 1996,
  section 8.5.2; discrete form: after each Euler step ``W <- W min(1, W_max / |W|_F)``;
  SMNN's ``psi <- min(psi, psi_max)`` on the ticks where the command saturates): the output
  weights and (under saturation) the switching gain stay bounded whatever the error does.
  Projection onto a convex set that holds the ideal weights does not increase the
  distance to them, so it keeps the proof's weight-error terms.
* SMNN's surface integral is held while the command saturates (conditional integration,
  Astrom & Hagglund, *Advanced PID Control*, 2006, section 3.5).

Nothing of this acts when nothing saturates: with ``sat(tau) == tau`` every tick,
``Delta tau = 0`` exactly, ``xi`` stays exactly 0, ``S - xi == S`` bit for bit, nothing is held, and
inside the balls the projection only reads the norms: the paper's law, bit for bit. Without
effort limits (``effort_limit = None``, the default outside a scenario, and the paper's
cases with ``limits = "none"``) the derived bounds are infinite. ``anti_windup = false``
gives the literal paper's law everywhere (no saturation in the controller, no ``xi``, no
projection).

The limits: ``effort_limit`` per actuator (``robot.tau_names``), ``None`` or ``inf`` for
unlimited; a scenario fills it from its actuator table (``[plant.actuators]``, the URDF's
by default). Derived bounds: ``a = |Mbar_0^-1 Bbar| E`` (the accelerations the actuators
can give, per reduced coordinate, at the neutral configuration) and ``g = |Bbar| E``
(the generalized forces); SMNN's ``W_max = 2 |a|``, ``psi_max = 2 max(a)``; NN's
``W_max = 2 |g|`` (its network outputs a generalized force).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from .._ranges import Range
from ..errors import ParameterError
from ._params import Params, flag, nested, number

__all__ = [
    "EffortParams",
    "SaturationParams",
    "coerce_limits",
    "effort_vector",
    "project_ball",
    "reachable",
    "saturate",
    "saturation_deficit",
]

#: a finite effort limit [N m or N] (``inf`` is read as unlimited before this check)
_LIMIT = Range(0.0, None, open_low=True)
#: how far beyond what the actuators can give the bounds reach (the ideal weights must lie
#: inside the ball; a margin of 2 leaves them room)
MARGIN = 2.0


@dataclasses.dataclass(frozen=True, kw_only=True)
class EffortParams(Params):
    """``effort_limit`` [N m or N] per actuator (``robot.tau_names``; None or ``inf``:
    unlimited): the nominal limits a controller's defaults are resolved with
    (:func:`mmctrl.controllers.tracking.torque_gains`); a scenario fills it from its
    actuator table."""

    effort_limit: tuple[float | None, ...] | None = nested(None)

    def _coerce_effort_limit(self, value: Any) -> tuple[float | None, ...] | None:
        return coerce_limits(type(self).__name__, "effort_limit", value)


def coerce_limits(owner: str, name: str, value: Any) -> tuple[float | None, ...] | None:
    """A per-actuator limit parameter (``effort_limit``, ``velocity_limit``) from a plain
    value: ``None`` (unlimited), one number > 0 for every actuator or one per actuator
    (``inf`` or ``None``: that one unlimited); ParameterError naming ``owner.name``
    otherwise. ``owner``: the parameter class's name; ``value``: the value given."""
    if value is None:
        return None
    items: Sequence[Any] = [value] if _real(value) else value
    if isinstance(value, (str, bytes, dict)) or not isinstance(items, Sequence | np.ndarray):
        raise ParameterError(
            f"{owner}.{name} must be a number > 0 (inf: unlimited) or a list of such "
            f"numbers (one per actuator), got {value!r}"
        )
    out: list[float | None] = []
    for item in items:
        if item is None:
            out.append(None)
            continue
        if _real(item) and float(item) == math.inf:
            out.append(None)
            continue
        problem = _LIMIT.problem(item)
        if problem is not None:
            raise ParameterError(f"{owner}.{name} entry {problem} (inf or None: unlimited)")
        out.append(float(item))
    if not out:
        raise ParameterError(f"{owner}.{name} is an empty list")
    return None if all(x is None for x in out) else tuple(out)


@dataclasses.dataclass(frozen=True, kw_only=True)
class SaturationParams(EffortParams):
    """The saturation-aware fields (module docstring): ``anti_windup`` (default true),
    ``effort_limit`` [N m or N] per actuator (None: unlimited, :class:`EffortParams`),
    ``K_xi`` [1/s] the auxiliary filter's rate, ``weight_bound`` and ``psi_max`` the
    projection balls' radii (None: derived from the limits; infinite without them)."""

    anti_windup: bool = flag(True)
    K_xi: float = number(10.0)
    weight_bound: float | None = number(None, optional=True)


def _real(value: Any) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(
        value, (bool, np.bool_)
    )


def effort_vector(limit: tuple[float | None, ...] | None, size: int, what: str) -> np.ndarray:
    """``effort_limit`` as ``size`` floats, ``inf`` where unlimited (read-only).

    ``limit``: the parameter (None, one entry for every actuator, or ``size`` entries);
    ``what`` names the actuators for the error on a wrong length.
    """
    if limit is None:
        out = np.full(size, math.inf)
    else:
        vals = [math.inf if x is None else float(x) for x in limit]
        if len(vals) == 1:
            vals = vals * size
        if len(vals) != size:
            raise ParameterError(
                f"effort_limit has {len(vals)} entries, expected {size} (one per {what})"
            )
        out = np.array(vals)
    out.setflags(write=False)
    return out


def reachable(matrix: np.ndarray, effort: np.ndarray) -> np.ndarray:
    """``|matrix| E`` row by row (``effort`` is ``E``), entries of ``matrix`` that are 0
    skipped (``0 inf`` is not NaN here): the largest ``|(matrix tau)_i|`` for
    ``|tau_j| <= E_j``."""
    absm = np.abs(np.asarray(matrix, dtype=float))
    return np.array(
        [sum(a * e for a, e in zip(row, effort.tolist()) if a != 0.0) for row in absm.tolist()]
    )


def saturate(tau: np.ndarray, effort: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool]:
    """``(sat_E(tau), sat_E(tau) - tau, clipped)`` element-wise with ``E = effort``,
    ``clipped`` whether any entry was beyond its limit (a NaN passes through, unclipped)."""
    above, below = tau > effort, tau < -effort
    tau_s = np.where(above, effort, np.where(below, -effort, tau))
    return tau_s, tau_s - tau, bool(np.any(above | below))


def saturation_deficit(
    Mbar: np.ndarray, Bbar: np.ndarray, dtau: np.ndarray, clipped: bool
) -> np.ndarray:
    """``Mbar^-1 Bbar Delta tau`` (``dtau`` is ``Delta tau``): the acceleration the clipped
    torque does not give (0, without a solve, when nothing was ``clipped``)."""
    if not clipped:
        return np.zeros_like(dtau)
    return np.asarray(np.linalg.solve(Mbar, Bbar @ dtau))


def project_ball(x: np.ndarray, bound: float) -> None:
    """``x <- x min(1, bound / |x|_F)`` in place: onto the Frobenius ball of radius
    ``bound`` (nothing changes inside it)."""
    norm = math.sqrt(float(np.sum(x * x)))
    if norm > bound:
        x *= bound / norm
