"""The MuJoCo plant's per-tick state read (:class:`mmctrl.plants.mujoco.MujocoPlant`).

One kernel, :func:`read_state`, turns MuJoCo's ``qpos`` and ``qvel`` into mmctrl's
coordinates and velocities, the base's attitude and the wheels' slip speeds, on the kernel paths of
:mod:`mmctrl.kernels.family` (compiled by numba, or run by CPython on lists: the same
operations in the same order). It replaces about 60 scalar Python operations per tick,
the largest share of the plant's own cost after MuJoCo's step. This module imports
neither numba nor MuJoCo.
"""

from __future__ import annotations

import math
import sys

import numpy as np

from .family import Family

__all__ = ["ENTRIES", "FAMILY", "OUT_SIZE", "WRITTEN", "read_state"]

#: the entry points and the 1-D arguments they write
ENTRIES = ("read_state",)
WRITTEN = ("coords", "eta", "out")
#: entries of ``out``: pitch, roll [rad], max |eta|, max(|x|, |y|) [m], the unwrapped
#: heading [rad], the right and left wheels' slip speeds [m/s]
OUT_SIZE = 7


def read_state(
    qpos: np.ndarray,
    qvel: np.ndarray,
    free_q: int,
    free_v: int,
    offset: np.ndarray,
    qpos_index: np.ndarray,
    arm_dofs: np.ndarray,
    theta: float,
    coords: np.ndarray,
    eta: np.ndarray,
    cvel: np.ndarray,
    geom_xpos: np.ndarray,
    subtree_com: np.ndarray,
    wheels: np.ndarray,
    radius: float,
    out: np.ndarray,
) -> bool:
    """Write ``coords`` and ``eta`` of MuJoCo's state; return whether it is finite.

    ``qpos``, ``qvel``: MuJoCo's state; ``free_q``, ``free_v``: the free joint's addresses
    in them; ``offset``: P0 in the root link frame; ``qpos_index``: the ``qpos`` address of
    each joint coordinate after ``x, y, theta``; ``arm_dofs``: the ``qvel`` address of each
    arm rate; ``theta``: the heading read last (the new one is unwrapped from it);
    ``coords``, ``eta``: written; ``cvel``, ``geom_xpos``, ``subtree_com``: MuJoCo's of
    this state (``mj_comVel`` done); ``wheels``: ``(body, sphere geom, body whose subtree
    mass centre is the body's velocity reference)`` of the right then the left wheel, six
    entries; ``radius``: the wheel radius [m]; ``out`` (:data:`OUT_SIZE`): pitch, roll
    (ZYX), the largest ``|eta|``, the larger of ``|x|, |y|``, the heading, and each wheel's
    slip speed: the ground-plane speed of the wheel material at the sphere's lowest point
    ``p``, ``v + w x (p - c)`` from MuJoCo's velocity ``(w, v)`` of the body at ``c``.
    Nothing is written when the state is not finite (a NaN or an inf; a sum beyond 1e308
    counts too).
    """
    total = 0.0
    for value in qpos:
        total += value
    for value in qvel:
        total += value
    if not math.isfinite(total):
        return False
    w = qpos[free_q + 3]
    x = qpos[free_q + 4]
    y = qpos[free_q + 5]
    z = qpos[free_q + 6]
    s = 2.0 / (w * w + x * x + y * y + z * z)  # rotation of a unit or near-unit quaternion
    r00 = 1.0 - s * (y * y + z * z)
    r01 = s * (x * y - w * z)
    r02 = s * (x * z + w * y)
    r10 = s * (x * y + w * z)
    r11 = 1.0 - s * (x * x + z * z)
    r12 = s * (y * z - w * x)
    r20 = s * (x * z - w * y)
    r21 = s * (y * z + w * x)
    r22 = 1.0 - s * (x * x + y * y)
    gx = offset[0]
    gy = offset[1]
    gz = offset[2]
    yaw = math.atan2(r10, r00)
    turn = yaw - theta
    theta = theta + (turn - 2.0 * math.pi * round(turn / (2.0 * math.pi)))
    x0 = qpos[free_q] + r00 * gx + r01 * gy + r02 * gz  # P0
    y0 = qpos[free_q + 1] + r10 * gx + r11 * gy + r12 * gz
    coords[0] = x0
    coords[1] = y0
    coords[2] = theta
    for i in range(len(qpos_index)):
        coords[3 + i] = qpos[qpos_index[i]]
    wx = qvel[free_v + 3]
    wy = qvel[free_v + 4]
    wz = qvel[free_v + 5]
    cx = wy * gz - wz * gy  # w x g (body frame)
    cy = wz * gx - wx * gz
    cz = wx * gy - wy * gx
    vx = qvel[free_v] + r00 * cx + r01 * cy + r02 * cz  # velocity of P0
    vy = qvel[free_v + 1] + r10 * cx + r11 * cy + r12 * cz
    v = vx * math.cos(yaw) + vy * math.sin(yaw)
    eta[0] = v
    eta[1] = wz
    speed = max(abs(v), abs(wz))
    for i in range(len(arm_dofs)):
        rate = qvel[arm_dofs[i]]
        eta[2 + i] = rate
        speed = max(speed, abs(rate))
    out[0] = math.asin(max(-1.0, min(1.0, -r20)))  # ZYX: pitch = asin(-R20)
    out[1] = math.atan2(r21, r22)  # roll
    out[2] = speed
    out[3] = max(abs(x0), abs(y0))
    out[4] = theta
    for side in range(2):
        body = wheels[3 * side]
        geom = wheels[3 * side + 1]
        ref = wheels[3 * side + 2]
        ox = cvel[body, 0]
        oy = cvel[body, 1]
        oz = cvel[body, 2]
        dx = geom_xpos[geom, 0] - subtree_com[ref, 0]  # p - c, p under the sphere's centre
        dy = geom_xpos[geom, 1] - subtree_com[ref, 1]
        dz = geom_xpos[geom, 2] - radius - subtree_com[ref, 2]
        sx = cvel[body, 3] + oy * dz - oz * dy
        sy = cvel[body, 4] + oz * dx - ox * dz
        out[5 + side] = math.sqrt(sx * sx + sy * sy)
    return True


FAMILY = Family((sys.modules[__name__],), ENTRIES, WRITTEN)
