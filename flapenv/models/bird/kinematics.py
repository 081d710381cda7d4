"""Wing skeleton, master feathers and edge polylines of the right wing (spec §4).

Everything is expressed in the wing frame W (x_w spanwise right, y_w up, z_w backward) with the
origin at the right shoulder. Pure functions of (time, gait, wing parameters).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .params import JOINT_NAMES, GaitParams, WingParams

__all__ = ["rot_x", "rot_y", "rot_z", "joint_angles", "Skeleton", "skeleton", "edges"]


def rot_x(a: float) -> np.ndarray:
    """Active right-handed rotation about x by ``a`` [rad]."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(a: float) -> np.ndarray:
    """Active right-handed rotation about y by ``a`` [rad]."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(a: float) -> np.ndarray:
    """Active right-handed rotation about z by ``a`` [rad]."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def joint_angles(t: float, gait: GaitParams) -> dict:
    """The seven joint angles [rad] at time ``t`` [s] (spec §4.1), keyed by code joint name."""
    wt = gait.omega * t
    return {n: law.q0 + law.amplitude * math.sin(wt + law.phase) for n, law in
            zip(JOINT_NAMES, gait.laws())}


@dataclass(frozen=True)
class Skeleton:
    """Bones, frames and master feathers of the right wing at one instant (spec §4.3-4.4).

    Attributes
    ----------
    angles : dict
        Joint angles [rad].
    R1, R2a, R2b, R4, R3 : ndarray (3, 3)
        Arm, forearm, forearm-with-twist, hand and shoulder-wrist frames.
    shoulder, elbow, wrist, hand_tip : ndarray (3,)
        Joint positions [m] (shoulder = origin).
    feathers : ndarray (7, 3)
        Master-feather vectors f_0..f_6 [m] (0 = outermost).
    feather_roots : ndarray (7, 3)
        Points of the skeleton the feathers are drawn from (for plotting only).
    k_x : float
        Stretch factor |K|/(l_arm + l_forearm) of the shoulder-wrist leading edge.
    """

    angles: dict
    R1: np.ndarray
    R2a: np.ndarray
    R2b: np.ndarray
    R4: np.ndarray
    R3: np.ndarray
    shoulder: np.ndarray
    elbow: np.ndarray
    wrist: np.ndarray
    hand_tip: np.ndarray
    feathers: np.ndarray
    feather_roots: np.ndarray
    k_x: float


def skeleton(t: float, gait: GaitParams, wing: WingParams) -> Skeleton:
    """Bones, frames and master feathers at time ``t`` (spec §4.3-4.4)."""
    q = joint_angles(t, gait)
    R1 = rot_x(q["shoulder_x"]) @ rot_z(q["shoulder_z"]) @ rot_y(q["shoulder_y"])
    R2a = R1 @ rot_y(q["elbow_y"])
    R2b = R2a @ rot_x(q["elbow_x"])
    R4 = R2b @ rot_y(q["wrist_y"]) @ rot_z(q["wrist_z"])

    E = wing.l_arm * R1[:, 0]
    K = E + wing.l_forearm * R2a[:, 0]
    H = K + wing.l_hand * R4[:, 0]

    ex3 = K / np.linalg.norm(K)
    ey3 = R1[:, 1]
    ez3 = np.cross(ex3, ey3)
    R3 = np.column_stack((ex3, ey3, ez3))
    k_x = float(np.linalg.norm(K)) / (wing.l_arm + wing.l_forearm)

    wz = q["wrist_z"]
    carriers = (
        R4,
        R4 @ rot_x(wz / 4.0),
        R2b @ rot_y(q["wrist_y"] / 2.0) @ rot_x(-wz / 2.0),
        R2a @ rot_x(q["elbow_x"] / 2.0) @ rot_y(q["wrist_y"] / 2.0) @ rot_x(-wz / 4.0),
        R1 @ rot_y(q["elbow_y"] / 2.0),
        R1 @ rot_y(q["elbow_y"] / 4.0),
        R1,
    )
    # f_i = P_i Ry(beta_i) (0, 0, L_i) = L_i P_i (sin beta_i, 0, cos beta_i)
    feathers = np.array([
        P @ (rot_y(beta) @ np.array([0.0, 0.0, L]))
        for P, beta, L in zip(carriers, wing.feather_pitch, wing.feather_lengths)
    ])
    roots = np.array([H, 0.5 * (K + H), K, 0.5 * (E + K), E, 0.5 * E, np.zeros(3)])
    return Skeleton(q, R1, R2a, R2b, R4, R3, np.zeros(3), E, K, H, feathers, roots, k_x)


def edges(sk: Skeleton, wing: WingParams) -> tuple[np.ndarray, np.ndarray]:
    """Leading edge (5, 3) and trailing edge (4, 3) polylines, root to tip (spec §4.5).

    With the code's four stations (shoulder, elbow, wrist, hand tip) the spanwise feather
    interpolation of spec §4.4 picks exactly the master feathers f6, f4, f2, f0.
    """
    r = wing.r_skin
    a = np.array([0.0, r * math.sin(math.pi), -r])  # front skin offset (code: angle pi)
    b = np.array([0.0, 0.0, r])  # back skin offset
    R3a = sk.R3 @ a
    R4a = sk.R4 @ a
    f = sk.feathers
    E, K, H = sk.elbow, sk.wrist, sk.hand_tip
    ex3 = sk.R3[:, 0]

    te = np.empty((4, 3))
    te[0] = sk.R1 @ b + f[6]
    te[1] = E + 0.5 * (sk.R1 @ b) + 0.5 * (sk.R2a @ b) + f[4]
    te[2] = K + 0.5 * (sk.R2b @ b) + 0.5 * (sk.R4 @ b) + f[2]
    te[3] = H + sk.R4 @ b + f[0]

    le = np.empty((5, 3))
    le[0] = R3a
    le[1] = sk.k_x * wing.l_arm * ex3 + R3a
    le[2] = 0.5 * (K + R3a) + 0.5 * (K + R4a)
    le[3] = H + R4a
    le[4] = te[3]
    return le, te
