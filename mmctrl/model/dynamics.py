"""Nonholonomic constraint projection and the reduced dynamics (paper eqs. 1-7).

With the planar root at P0 and its body-frame velocity ``(v_x, v_y, omega)``, the
constraints of a differential drive are linear with constant coefficients:

* no side slip:  ``v_y = 0``
* rolling, wheel k at lateral offset ``y_k`` with axis sign ``s_k``:
  ``r s_k thetadot_k = v_x - y_k omega``  (``y_R = -b``, ``y_L = +b``)

so ``A`` (3 x nv) and the null-space basis ``S`` (nv x n) are constant and
``Sdot = 0``. With ``v = S eta`` and Pinocchio's joint-space terms
``M(q) vdot + C(q, v) v + g(q) = B tau + A^T lambda``, the reduced model is

    Mbar = S^T M S,   Cbar = S^T (M Sdot + C S) = S^T C S,   Gbar = S^T g,   Bbar = S^T B

and ``Mbar etadot + Cbar eta + Gbar = Bbar tau`` (the constraint forces drop out since
``S^T A^T = 0``). Friction and disturbance enter directly in reduced coordinates.
"""

from __future__ import annotations

import dataclasses
import types
from collections.abc import Sequence
from typing import Any

import numpy as np
import pinocchio as pin

from ..kernels import plant as plant_kernels
from ..kernels.family import PATHS, PURE_PYTHON_ENV, pure_python_forced, resolve_path
from .robot import Robot

__all__ = [
    "PATHS",
    "PURE_PYTHON_ENV",
    "ReducedDynamics",
    "ReducedTerms",
    "constraint_matrix",
    "input_matrix",
    "interaction",
    "invariant_checks",
    "is_vector",
    "joint_stops",
    "make_pack",
    "mass_derivative",
    "plant_kernel_set",
    "pure_python_forced",
    "selection_matrix",
    "solve_error",
]

_F64 = np.dtype(np.float64)


def plant_kernel_set(path: str) -> types.SimpleNamespace:
    """The plant's kernels (:mod:`mmctrl.kernels.plant`) on ``path``: ``"compiled"``
    (numba, imported here on first use, not when :mod:`mmctrl` is) or ``"interpreted"``."""
    return plant_kernels.FAMILY.kernels(path)


def is_vector(x: object, size: int) -> bool:
    """``x`` is a float64 ndarray of shape ``(size,)``: an input the kernels take as is."""
    return type(x) is np.ndarray and x.dtype is _F64 and x.shape == (size,)


def solve_error(status: int) -> Exception:
    """The exception SciPy's ``cho_factor``/``cho_solve`` raise for a kernel's status."""
    if status > 0:
        return np.linalg.LinAlgError(
            f"{status}-th leading minor of the array is not positive definite"
        )
    return ValueError("array must not contain infs or NaNs")


def make_pack(
    robot: Robot,
    S: np.ndarray,
    Bbar: np.ndarray,
    stops: Sequence[tuple[int, int, float, float]] = (),
) -> plant_kernels.Pack:
    """The plant kernels' buffers (:class:`mmctrl.kernels.plant.Pack`) of ``robot``.

    ``S`` (nv x n): the selection matrix (:func:`selection_matrix`); ``Bbar`` (n x n): the
    reduced input matrix ``S^T B``; ``stops``: the joint stops of the RK4 stages, ``(a,
    iq, lower, upper)`` each (:func:`joint_stops`; none by default).
    """
    iq_c, iv_c, iq_l, iv_l = robot.joint_index_pairs
    return plant_kernels.Pack(
        robot.nq,
        S,
        Bbar,
        [(int(a), int(b)) for a, b in zip(iq_c, iv_c)],
        [(int(a), int(b)) for a, b in zip(iq_l, iv_l)],
        stops,
    )


def joint_stops(robot: Robot) -> tuple[tuple[int, int, float, float], ...]:
    """``(a, iq, lower, upper)`` of every arm joint of ``robot`` with a finite URDF range
    (:meth:`~mmctrl.model.robot.Robot.joint_ranges`): its reduced coordinate ``a`` (``S[:,
    a]`` is the joint's unit vector), its position's index ``iq`` in Pinocchio's ``q`` and
    its range [rad or m]."""
    model = robot.model
    position = {name: 2 + k for k, name in enumerate(robot.arm_joints)}
    out = []
    for name, (_, lower, upper) in robot.joint_ranges().items():
        iq = int(model.joints[model.getJointId(name)].idx_q)
        out.append((position[name], iq, lower, upper))
    return tuple(out)


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


def selection_matrix(robot: Robot) -> np.ndarray:
    """``S`` (nv x n) of ``robot``: ``v = S eta`` for ``eta = (v, omega, arm joint rates)``."""
    S = np.zeros((robot.nv, robot.n))
    S[0, 0] = 1.0  # v_x = v
    S[2, 1] = 1.0  # omega
    r = robot.radius
    for wheel in (robot.right_wheel, robot.left_wheel):
        S[wheel.v_index, 0] = wheel.axis_sign / r
        S[wheel.v_index, 1] = -wheel.axis_sign * wheel.y_offset / r
    for k, iv in enumerate(robot.arm_v_indices):
        S[iv, 2 + k] = 1.0
    return S


def constraint_matrix(robot: Robot) -> np.ndarray:
    """``A`` (3 x nv) of ``robot`` with ``A v = 0``: no side slip, then rolling of right and
    left wheel."""
    A = np.zeros((3, robot.nv))
    A[0, 1] = 1.0
    for row, wheel in enumerate((robot.right_wheel, robot.left_wheel), start=1):
        A[row, 0] = -1.0
        A[row, 2] = wheel.y_offset
        A[row, wheel.v_index] = robot.radius * wheel.axis_sign
    return A


def input_matrix(robot: Robot) -> np.ndarray:
    """``B`` (nv x n) of ``robot``: generalized forces of ``tau = (tau_R, tau_L, arm torques)``."""
    B = np.zeros((robot.nv, robot.n))
    B[robot.right_wheel.v_index, 0] = 1.0
    B[robot.left_wheel.v_index, 1] = 1.0
    for k, iv in enumerate(robot.arm_v_indices):
        B[iv, 2 + k] = 1.0
    return B


@dataclasses.dataclass(frozen=True)
class ReducedTerms:
    """The reduced model at one state ``(q, eta)``.

    ``Mbar etadot + Cbar eta + Gbar = Bbar tau`` (plus friction and disturbance).
    """

    Mbar: np.ndarray  # (n, n) reduced inertia, symmetric positive definite
    Cbar: np.ndarray  # (n, n) reduced Coriolis/centripetal matrix
    Gbar: np.ndarray  # (n,) reduced gravity
    Bbar: np.ndarray  # (n, n) reduced input matrix
    subsystems: dict[str, np.ndarray]  # name -> indices into eta (base, arms)

    def block(self, matrix: str, row: str, col: str) -> np.ndarray:
        """Sub-block of ``Mbar``, ``Cbar`` or ``Bbar`` for two subsystems (eq. 4-7)."""
        m = getattr(self, matrix)
        return np.asarray(m[np.ix_(self.subsystems[row], self.subsystems[col])])


def interaction(
    terms: ReducedTerms, eta: np.ndarray, eta_dot: np.ndarray, of: str, by: str
) -> np.ndarray:
    """Interaction force on subsystem ``of`` caused by subsystem ``by`` (paper eqs. 4-6).

    ``f_{of,by} = Mbar_{of,by} etadot_by + Cbar_{of,by} eta_by``; e.g. ``of="base",
    by="right"`` is the paper's ``fbar_vr`` and ``of="right", by="base"`` its ``f_rv``.
    ``terms``: the reduced model at the state; ``eta``, ``eta_dot`` (n): the reduced
    velocity and its rate.
    """
    i, j = terms.subsystems[of], terms.subsystems[by]
    return np.asarray(terms.Mbar[np.ix_(i, j)] @ eta_dot[j] + terms.Cbar[np.ix_(i, j)] @ eta[j])


class ReducedDynamics:
    """Evaluates the reduced model of a robot on a given Pinocchio model.

    The controllers build one on ``robot.model`` (the nominal model); the true plant
    builds one on its own perturbed copy. ``q`` is always a Pinocchio configuration (see
    :meth:`Robot.configuration`).

    ``path`` (:mod:`mmctrl.kernels.family`): ``"compiled"`` (numba kernels on preallocated
    buffers: ``S^T M S`` from the nonzeros of ``S`` and the upper triangle of ``crba``'s
    ``M``, a small Cholesky solve), ``"interpreted"`` (the same kernels run by CPython) or
    ``"numpy"`` (the numpy formulas, the specification); all agree to rounding (~1e-15
    relative). The default is ``"compiled"`` when numba imports, ``"interpreted"``
    otherwise or with ``MMCTRL_PURE_PYTHON=1``; ``"compiled"`` without numba raises
    :class:`~mmctrl.kernels.family.PathUnavailable`. A model whose sizes are not the
    robot's runs the numpy formulas (:attr:`path` says ``"numpy"``). Inputs the kernels do
    not take as they are (lists, other dtypes, wrong shapes) go through the numpy
    formulas, with their errors.

    An instance owns its ``pin.Data`` and its work buffers: it is not thread-safe, use one
    per thread. Every method returns new arrays.
    """

    def __init__(
        self, robot: Robot, model: pin.Model | None = None, *, path: str | None = None
    ) -> None:
        self.robot = robot
        self.model = robot.model if model is None else model
        self.data = self.model.createData()
        self.S = _readonly(selection_matrix(robot))
        self.A = _readonly(constraint_matrix(robot))
        self.B = _readonly(input_matrix(robot))
        self.Bbar = _readonly(self.S.T @ self.B)
        self.subsystems = robot.subsystems()
        self._St = np.ascontiguousarray(self.S.T)
        self._n = robot.n
        self._nv = robot.nv
        self.path: str = resolve_path(path, "ReducedDynamics")
        if self.model.nq != robot.nq or self.model.nv != robot.nv:
            self.path = "numpy"  # not the robot's model: the numpy formulas raise on the sizes
        #: the plant kernels of :attr:`path` (``None`` on the numpy path) and their buffers
        self.kernels: Any = None if self.path == "numpy" else plant_kernel_set(self.path)
        self.pack: Any = None if self.kernels is None else make_pack(robot, self.S, self.Bbar)

    @property
    def n(self) -> int:
        return self.robot.n

    def velocity(self, eta: np.ndarray) -> np.ndarray:
        """Joint-space velocity ``v = S eta``."""
        kern = self.kernels
        if kern is not None and is_vector(eta, self._n):
            out = np.empty(self._nv)
            kern.lift_vector(eta, out, self.pack.ip, self.pack.w)
            return out
        return np.asarray(self.S @ eta)

    def mass(self, q: np.ndarray) -> np.ndarray:
        """``Mbar = S^T M S`` (symmetric positive definite)."""
        M = pin.crba(self.model, self.data, q)  # fills the upper triangle only
        kern = self.kernels
        if kern is not None:  # the kernel reads the upper triangle
            out = np.empty((self._n, self._n))
            kern.reduce_upper(M, out, self.pack.ip, self.pack.w)
            return out
        M = np.triu(M) + np.triu(M, 1).T
        return np.asarray(self._St @ M @ self.S)

    def _lifted(self, eta: np.ndarray) -> np.ndarray | None:
        """``v = S eta`` in the pack by the kernels (a view), or ``None`` on the numpy path
        (or for an input the kernels do not take)."""
        kern, pack = self.kernels, self.pack
        if kern is None or not is_vector(eta, self._n):
            return None
        kern.lift_vector(eta, pack.v, pack.ip, pack.w)
        return pack.v  # type: ignore[no-any-return]

    def bias(self, q: np.ndarray, eta: np.ndarray) -> np.ndarray:
        """``Cbar eta + Gbar = S^T nle(q, S eta)``."""
        v = self._lifted(eta)
        if v is None:
            nle = pin.nonLinearEffects(self.model, self.data, q, self.S @ eta)
            return np.asarray(self._St @ nle)
        out = np.empty(self._n)
        nle = pin.nonLinearEffects(self.model, self.data, q, v)
        self.kernels.project_vector(nle, out, self.pack.ip, self.pack.w)
        return out

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """``Gbar = S^T g(q)``."""
        g = pin.computeGeneralizedGravity(self.model, self.data, q)
        if self.kernels is None:
            return np.asarray(self._St @ g)
        out = np.empty(self._n)
        self.kernels.project_vector(g, out, self.pack.ip, self.pack.w)
        return out

    def coriolis(self, q: np.ndarray, eta: np.ndarray) -> np.ndarray:
        """``Cbar = S^T C(q, S eta) S`` from ``pin.computeCoriolisMatrix`` (``Sdot = 0``)."""
        v = self._lifted(eta)
        if v is None:
            C = pin.computeCoriolisMatrix(self.model, self.data, q, self.S @ eta)
            return np.asarray(self._St @ C @ self.S)
        out = np.empty((self._n, self._n))
        C = pin.computeCoriolisMatrix(self.model, self.data, q, v)
        self.kernels.reduce_full(C, out, self.pack.ip, self.pack.w)
        return out

    def terms(self, q: np.ndarray, eta: np.ndarray) -> ReducedTerms:
        """All reduced terms at ``(q, eta)``."""
        return ReducedTerms(
            Mbar=self.mass(q),
            Cbar=self.coriolis(q, eta),
            Gbar=self.gravity(q),
            Bbar=self.Bbar,
            subsystems=self.subsystems,
        )

    def mass_and_bias(self, q: np.ndarray, eta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(Mbar, Cbar eta + Gbar)``: what a forward-dynamics step needs."""
        return self.mass(q), self.bias(q, eta)

    def kinetic_energy(self, q: np.ndarray, eta: np.ndarray) -> float:
        return float(0.5 * eta @ self.mass(q) @ eta)

    def potential_energy(self, q: np.ndarray) -> float:
        return float(pin.computePotentialEnergy(self.model, self.data, q))

    def forward(
        self,
        q: np.ndarray,
        eta: np.ndarray,
        tau: np.ndarray,
        friction: np.ndarray,
        disturbance: np.ndarray,
    ) -> np.ndarray:
        """``Mbar^-1 (Bbar tau - (Cbar eta + Gbar) - friction eta - disturbance)`` by the kernels.

        Not on the numpy path; ``eta``, ``tau``, ``friction`` and ``disturbance`` float64
        vectors of size n (the caller checks with :func:`is_vector`); raises what
        ``cho_factor`` would.
        """
        kern, pack = self.kernels, self.pack
        assert kern is not None
        kern.lift_vector(eta, pack.v, pack.ip, pack.w)
        M = pin.crba(self.model, self.data, q)
        nle = pin.nonLinearEffects(self.model, self.data, q, pack.v)
        out = np.empty(self._n)
        status = kern.forward(M, nle, eta, tau, friction, disturbance, out, pack.ip, pack.w)
        if status != 0:
            raise solve_error(status)
        return out


def mass_derivative(
    dyn: ReducedDynamics, q: np.ndarray, eta: np.ndarray, h: float = 1e-6
) -> np.ndarray:
    """``d(Mbar)/dt`` along ``v = S eta`` by central differences on the configuration manifold.

    ``dyn``: the reduced model; ``q``: a Pinocchio configuration; ``eta`` (n): the reduced
    velocity; ``h``: the time step [s] of the differences.
    """
    v = dyn.velocity(eta)
    q_plus = pin.integrate(dyn.model, q, v * h)
    q_minus = pin.integrate(dyn.model, q, -v * h)
    return (dyn.mass(q_plus) - dyn.mass(q_minus)) / (2.0 * h)


def invariant_checks(
    dyn: ReducedDynamics, q: np.ndarray, eta: np.ndarray
) -> dict[str, float | bool]:
    """The invariants every reduction must pass (docs/model.md section 2.3), at one state.

    ``AS_max_abs``: max |A S|; ``Mbar_spd``: Mbar symmetric positive definite;
    ``passivity_max_abs``: max |N + N^T| for ``N = dMbar/dt - 2 Cbar`` (zero when N is
    skew-symmetric); ``nle_max_abs``: max |C v + g - nle|. ``dyn``: the reduced model
    checked; ``q``: a Pinocchio configuration; ``eta`` (n): the reduced velocity.
    """
    Mbar = dyn.mass(q)
    sym = float(np.max(np.abs(Mbar - Mbar.T)))
    eig_min = float(np.linalg.eigvalsh(0.5 * (Mbar + Mbar.T)).min())
    N = mass_derivative(dyn, q, eta) - 2.0 * dyn.coriolis(q, eta)
    v = dyn.velocity(eta)
    C = pin.computeCoriolisMatrix(dyn.model, dyn.data, q, v)
    g = pin.computeGeneralizedGravity(dyn.model, dyn.data, q)
    nle = pin.nonLinearEffects(dyn.model, dyn.data, q, v)
    return {
        "AS_max_abs": float(np.max(np.abs(dyn.A @ dyn.S))),
        "Mbar_spd": bool(sym <= 1e-9 * max(1.0, float(np.max(np.abs(Mbar)))) and eig_min > 0),
        "Mbar_min_eigenvalue": eig_min,
        "passivity_max_abs": float(np.max(np.abs(N + N.T))),
        "nle_max_abs": float(np.max(np.abs(C @ v + g - nle))),
    }
