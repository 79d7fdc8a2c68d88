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

import numpy as np
import pinocchio as pin

from .robot import Robot

__all__ = [
    "ReducedDynamics",
    "ReducedTerms",
    "constraint_matrix",
    "input_matrix",
    "interaction",
    "selection_matrix",
]


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


def selection_matrix(robot: Robot) -> np.ndarray:
    """``S`` (nv x n): ``v = S eta`` for ``eta = (v, omega, arm joint rates)``."""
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
    """``A`` (3 x nv) with ``A v = 0``: no side slip, then rolling of right and left wheel."""
    A = np.zeros((3, robot.nv))
    A[0, 1] = 1.0
    for row, wheel in enumerate((robot.right_wheel, robot.left_wheel), start=1):
        A[row, 0] = -1.0
        A[row, 2] = wheel.y_offset
        A[row, wheel.v_index] = robot.radius * wheel.axis_sign
    return A


def input_matrix(robot: Robot) -> np.ndarray:
    """``B`` (nv x n): generalized forces of ``tau = (tau_R, tau_L, arm torques)``."""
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
    """
    i, j = terms.subsystems[of], terms.subsystems[by]
    return np.asarray(
        terms.Mbar[np.ix_(i, j)] @ eta_dot[j] + terms.Cbar[np.ix_(i, j)] @ eta[j]
    )


class ReducedDynamics:
    """Evaluates the reduced model of a robot on a given Pinocchio model.

    The controllers build one on ``robot.model`` (the nominal model); the true plant
    builds one on its own perturbed copy. It owns its ``pin.Data``: one instance per
    thread. ``q`` is always a Pinocchio configuration (see :meth:`Robot.configuration`).
    """

    def __init__(self, robot: Robot, model: pin.Model | None = None) -> None:
        self.robot = robot
        self.model = robot.model if model is None else model
        self.data = self.model.createData()
        self.S = _readonly(selection_matrix(robot))
        self.A = _readonly(constraint_matrix(robot))
        self.B = _readonly(input_matrix(robot))
        self.Bbar = _readonly(self.S.T @ self.B)
        self.subsystems = robot.subsystems()
        self._St = np.ascontiguousarray(self.S.T)

    @property
    def n(self) -> int:
        return self.robot.n

    def velocity(self, eta: np.ndarray) -> np.ndarray:
        """Joint-space velocity ``v = S eta``."""
        return np.asarray(self.S @ eta)

    def mass(self, q: np.ndarray) -> np.ndarray:
        """``Mbar = S^T M S`` (symmetric positive definite)."""
        M = pin.crba(self.model, self.data, q)
        M = np.triu(M) + np.triu(M, 1).T  # crba fills the upper triangle only
        return np.asarray(self._St @ M @ self.S)

    def bias(self, q: np.ndarray, eta: np.ndarray) -> np.ndarray:
        """``Cbar eta + Gbar = S^T nle(q, S eta)``."""
        nle = pin.nonLinearEffects(self.model, self.data, q, self.S @ eta)
        return np.asarray(self._St @ nle)

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """``Gbar = S^T g(q)``."""
        return np.asarray(self._St @ pin.computeGeneralizedGravity(self.model, self.data, q))

    def coriolis(self, q: np.ndarray, eta: np.ndarray) -> np.ndarray:
        """``Cbar = S^T C(q, S eta) S`` from ``pin.computeCoriolisMatrix`` (``Sdot = 0``)."""
        C = pin.computeCoriolisMatrix(self.model, self.data, q, self.S @ eta)
        return np.asarray(self._St @ C @ self.S)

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


def mass_derivative(dyn: ReducedDynamics, q: np.ndarray, eta: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """``d(Mbar)/dt`` along ``v = S eta`` by central differences on the configuration manifold."""
    v = dyn.velocity(eta)
    q_plus = pin.integrate(dyn.model, q, v * h)
    q_minus = pin.integrate(dyn.model, q, -v * h)
    return (dyn.mass(q_plus) - dyn.mass(q_minus)) / (2.0 * h)


def invariant_checks(dyn: ReducedDynamics, q: np.ndarray, eta: np.ndarray) -> dict[str, float | bool]:
    """The invariants every reduction must pass (MODEL.md 2), at one state.

    ``AS_max_abs``: max |A S|; ``Mbar_spd``: Mbar symmetric positive definite;
    ``passivity_max_abs``: max |N + N^T| for ``N = dMbar/dt - 2 Cbar`` (zero when N is
    skew-symmetric); ``nle_max_abs``: max |C v + g - nle|.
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
