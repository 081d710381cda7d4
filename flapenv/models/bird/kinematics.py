"""Wing skeleton, master feathers and edge polylines of the right wing (spec §4).

Everything is expressed in the wing frame W (x_w spanwise right, y_w up, z_w backward) with the
origin at the right shoulder. Functions are vectorised over a leading batch of time instants.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, fields

import numpy as np

from .params import JOINT_NAMES, GaitParams, WingParams

__all__ = ["rot_x", "rot_y", "rot_z", "joint_angles", "joint_angle_array", "Skeleton", "skeleton",
           "edges"]


def _rot(a, i, j, k):
    """Rotation about axis k: R[i,i] = R[j,j] = cos a, R[i,j] = -sin a, R[j,i] = sin a."""
    a = np.asarray(a, dtype=float)
    c, s = np.cos(a), np.sin(a)
    R = np.zeros(a.shape + (3, 3))
    R[..., i, i] = c
    R[..., j, j] = c
    R[..., i, j] = -s
    R[..., j, i] = s
    R[..., k, k] = 1.0
    return R


def rot_x(a) -> np.ndarray:
    """Active right-handed rotation(s) about x by ``a`` [rad]; shape a.shape + (3, 3)."""
    return _rot(a, 1, 2, 0)


def rot_y(a) -> np.ndarray:
    """Active right-handed rotation(s) about y by ``a`` [rad]; shape a.shape + (3, 3)."""
    return _rot(a, 2, 0, 1)


def rot_z(a) -> np.ndarray:
    """Active right-handed rotation(s) about z by ``a`` [rad]; shape a.shape + (3, 3)."""
    return _rot(a, 0, 1, 2)


def joint_angle_array(t, gait: GaitParams) -> np.ndarray:
    """Joint angles [rad] at time(s) ``t``, shape t.shape + (7,), in :data:`JOINT_NAMES` order."""
    laws = gait.laws()
    q0 = np.array([law.q0 for law in laws])
    amp = np.array([law.amplitude for law in laws])
    ph = np.array([law.phase for law in laws])
    wt = gait.omega * np.asarray(t, dtype=float)
    return q0 + amp * np.sin(wt[..., None] + ph)


def joint_angles(t, gait: GaitParams) -> dict:
    """The seven joint angles [rad] at time(s) ``t`` [s] (spec §4.1), keyed by code joint name."""
    qa = joint_angle_array(t, gait)
    return {n: qa[..., i] for i, n in enumerate(JOINT_NAMES)}


@dataclass(frozen=True)
class Skeleton:
    """Bones, frames and master feathers of the right wing (spec §4.3-4.4).

    Arrays carry an optional leading batch axis (one entry per time instant).

    Attributes
    ----------
    angles : dict
        Joint angles [rad].
    R1, R2a, R2b, R4, R3 : ndarray (..., 3, 3)
        Arm, forearm, forearm-with-twist, hand and shoulder-wrist frames.
    elbow, wrist, hand_tip : ndarray (..., 3)
        Joint positions [m] (shoulder = origin).
    feathers : ndarray (..., 7, 3)
        Master-feather vectors f_0..f_6 [m] (0 = outermost).
    feather_roots : ndarray (..., 7, 3)
        Skeleton points the feathers are drawn from (plotting only).
    k_x : ndarray (...)
        Stretch factor |K|/(l_arm + l_forearm) of the shoulder-wrist leading edge.
    """

    angles: dict
    R1: np.ndarray
    R2a: np.ndarray
    R2b: np.ndarray
    R4: np.ndarray
    R3: np.ndarray
    elbow: np.ndarray
    wrist: np.ndarray
    hand_tip: np.ndarray
    feathers: np.ndarray
    feather_roots: np.ndarray
    k_x: np.ndarray

    @property
    def shoulder(self):
        return np.zeros_like(self.elbow)

    def take(self, k):
        """Entry (or sub-batch) ``k`` of a batched skeleton."""
        kw = {f.name: getattr(self, f.name)[k] for f in fields(self) if f.name != "angles"}
        return Skeleton(angles={n: v[k] for n, v in self.angles.items()}, **kw)


def _mv(R, v):
    """Batched matrix-vector product R (..., 3, 3) @ v (..., 3)."""
    return np.einsum("...ij,...j->...i", R, v)


# Elementary rotation angles as linear combinations of the joint angles (JOINT_NAMES order:
# sx, sz, sy, ey, ex, wy, wz). Products with 0/1/powers of 2 are exact, so a matmul reproduces
# the code's angle arithmetic bit for bit.
_CX = np.zeros((7, 6))  # x rotations: sx, ex, wz/4, -wz/2, ex/2, -wz/4
_CX[0, 0], _CX[4, 1], _CX[6, 2], _CX[6, 3], _CX[4, 4], _CX[6, 5] = 1, 1, 0.25, -0.5, 0.5, -0.25
_CY = np.zeros((7, 6))  # y rotations: sy, ey, wy, wy/2, ey/2, ey/4
_CY[2, 0], _CY[3, 1], _CY[5, 2], _CY[5, 3], _CY[3, 4], _CY[3, 5] = 1, 1, 1, 0.5, 0.5, 0.25
_CZ = np.zeros((7, 2))  # z rotations: sz, wz
_CZ[1, 0], _CZ[6, 1] = 1, 1


@functools.lru_cache(maxsize=64)
def _feather_vectors(pitch: tuple, lengths: tuple) -> np.ndarray:
    """Ry(beta_i) (0, 0, L_i) = (L_i sin beta_i, 0, L_i cos beta_i), shape (7, 3)."""
    return np.array([[L * math.sin(b), 0.0, L * math.cos(b)] for b, L in zip(pitch, lengths)])


def skeleton(t, gait: GaitParams, wing: WingParams) -> Skeleton:
    """Bones, frames and master feathers at time(s) ``t`` (spec §4.3-4.4)."""
    qa = joint_angle_array(t, gait)
    Rx = rot_x(qa @ _CX)
    Ry = rot_y(qa @ _CY)
    Rz = rot_z(qa @ _CZ)
    R1 = Rx[..., 0, :, :] @ Rz[..., 0, :, :] @ Ry[..., 0, :, :]
    R2a = R1 @ Ry[..., 1, :, :]
    R2b = R2a @ Rx[..., 1, :, :]
    R4 = R2b @ Ry[..., 2, :, :] @ Rz[..., 1, :, :]

    E = wing.l_arm * R1[..., :, 0]
    K = E + wing.l_forearm * R2a[..., :, 0]
    H = K + wing.l_hand * R4[..., :, 0]

    Kn = np.sqrt(np.sum(K * K, axis=-1))
    R3 = np.empty(R1.shape)
    ex3 = R3[..., :, 0] = K / Kn[..., None]
    ey3 = R3[..., :, 1] = R1[..., :, 1]
    R3[..., 0, 2] = ex3[..., 1] * ey3[..., 2] - ex3[..., 2] * ey3[..., 1]
    R3[..., 1, 2] = ex3[..., 2] * ey3[..., 0] - ex3[..., 0] * ey3[..., 2]
    R3[..., 2, 2] = ex3[..., 0] * ey3[..., 1] - ex3[..., 1] * ey3[..., 0]
    k_x = Kn / (wing.l_arm + wing.l_forearm)

    # master-feather carriers P_0..P_6 (spec §4.4)
    P = np.empty(R1.shape[:-2] + (7, 3, 3))
    P[..., 0, :, :] = R4
    np.matmul(R4, Rx[..., 2, :, :], out=P[..., 1, :, :])
    P[..., 2, :, :] = R2b @ Ry[..., 3, :, :] @ Rx[..., 3, :, :]
    P[..., 3, :, :] = R2a @ Rx[..., 4, :, :] @ Ry[..., 3, :, :] @ Rx[..., 5, :, :]
    np.matmul(R1, Ry[..., 4, :, :], out=P[..., 4, :, :])
    np.matmul(R1, Ry[..., 5, :, :], out=P[..., 5, :, :])
    P[..., 6, :, :] = R1
    feathers = np.einsum("...fij,fj->...fi", P,
                         _feather_vectors(wing.feather_pitch, wing.feather_lengths))
    roots = np.empty(feathers.shape)
    roots[..., 0, :] = H
    roots[..., 1, :] = 0.5 * (K + H)
    roots[..., 2, :] = K
    roots[..., 3, :] = 0.5 * (E + K)
    roots[..., 4, :] = E
    roots[..., 5, :] = 0.5 * E
    roots[..., 6, :] = 0.0
    q = {n: qa[..., i] for i, n in enumerate(JOINT_NAMES)}
    return Skeleton(q, R1, R2a, R2b, R4, R3, E, K, H, feathers, roots, k_x)


def edges(sk: Skeleton, wing: WingParams) -> tuple[np.ndarray, np.ndarray]:
    """Leading edge (..., 5, 3) and trailing edge (..., 4, 3) polylines, root to tip (§4.5).

    With the code's four stations (shoulder, elbow, wrist, hand tip) the spanwise feather
    interpolation of spec §4.4 picks exactly the master feathers f6, f4, f2, f0.
    """
    r = wing.r_skin
    a = np.array([0.0, r * math.sin(math.pi), -r])  # front skin offset (code: angle pi)
    b = np.array([0.0, 0.0, r])  # back skin offset
    R3a = _mv(sk.R3, a)
    R4a = _mv(sk.R4, a)
    R1b, R2ab, R2bb, R4b = (_mv(R, b) for R in (sk.R1, sk.R2a, sk.R2b, sk.R4))
    f = sk.feathers
    E, K, H = sk.elbow, sk.wrist, sk.hand_tip
    ex3 = sk.R3[..., :, 0]

    te = np.empty(E.shape[:-1] + (4, 3))
    te[..., 0, :] = R1b + f[..., 6, :]
    te[..., 1, :] = E + 0.5 * R1b + 0.5 * R2ab + f[..., 4, :]
    te[..., 2, :] = K + 0.5 * R2bb + 0.5 * R4b + f[..., 2, :]
    te[..., 3, :] = H + R4b + f[..., 0, :]
    le = np.empty(E.shape[:-1] + (5, 3))
    le[..., 0, :] = R3a
    le[..., 1, :] = (sk.k_x * wing.l_arm)[..., None] * ex3 + R3a
    le[..., 2, :] = 0.5 * (K + R3a) + 0.5 * (K + R4a)
    le[..., 3, :] = H + R4a
    le[..., 4, :] = te[..., 3, :]
    return le, te
