"""Wing skeleton, master feathers and edge polylines of the right wing (spec §4).

Everything is expressed in the wing frame W (x_w spanwise right, y_w up, z_w backward) with the
origin at the right shoulder. Functions are vectorised over a leading batch of time instants.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from .params import JOINT_NAMES, GaitParams, WingParams

__all__ = ["rot_x", "rot_y", "rot_z", "joint_angles", "Skeleton", "skeleton", "edges"]


def rot_x(a) -> np.ndarray:
    """Active right-handed rotation(s) about x by ``a`` [rad]; shape a.shape + (3, 3)."""
    a = np.asarray(a, dtype=float)
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack((np.stack((o, z, z), -1), np.stack((z, c, -s), -1),
                     np.stack((z, s, c), -1)), -2)


def rot_y(a) -> np.ndarray:
    """Active right-handed rotation(s) about y by ``a`` [rad]; shape a.shape + (3, 3)."""
    a = np.asarray(a, dtype=float)
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack((np.stack((c, z, s), -1), np.stack((z, o, z), -1),
                     np.stack((-s, z, c), -1)), -2)


def rot_z(a) -> np.ndarray:
    """Active right-handed rotation(s) about z by ``a`` [rad]; shape a.shape + (3, 3)."""
    a = np.asarray(a, dtype=float)
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack((np.stack((c, -s, z), -1), np.stack((s, c, z), -1),
                     np.stack((z, z, o), -1)), -2)


def joint_angles(t, gait: GaitParams) -> dict:
    """The seven joint angles [rad] at time(s) ``t`` [s] (spec §4.1), keyed by code joint name."""
    wt = gait.omega * np.asarray(t, dtype=float)
    return {n: law.q0 + law.amplitude * np.sin(wt + law.phase)
            for n, law in zip(JOINT_NAMES, gait.laws())}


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


def skeleton(t, gait: GaitParams, wing: WingParams) -> Skeleton:
    """Bones, frames and master feathers at time(s) ``t`` (spec §4.3-4.4)."""
    q = joint_angles(t, gait)
    R1 = rot_x(q["shoulder_x"]) @ rot_z(q["shoulder_z"]) @ rot_y(q["shoulder_y"])
    R2a = R1 @ rot_y(q["elbow_y"])
    R2b = R2a @ rot_x(q["elbow_x"])
    R4 = R2b @ rot_y(q["wrist_y"]) @ rot_z(q["wrist_z"])

    E = wing.l_arm * R1[..., :, 0]
    K = E + wing.l_forearm * R2a[..., :, 0]
    H = K + wing.l_hand * R4[..., :, 0]

    Kn = np.sqrt(np.sum(K * K, axis=-1))
    ex3 = K / Kn[..., None]
    ey3 = R1[..., :, 1]
    ez3 = np.cross(ex3, ey3)
    R3 = np.stack((ex3, ey3, ez3), axis=-1)
    k_x = Kn / (wing.l_arm + wing.l_forearm)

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
    # f_i = P_i Ry(beta_i) (0, 0, L_i)
    feathers = np.stack([
        _mv(P, rot_y(beta) @ np.array([0.0, 0.0, L]))
        for P, beta, L in zip(carriers, wing.feather_pitch, wing.feather_lengths)
    ], axis=-2)
    zero = np.zeros_like(E)
    roots = np.stack([H, 0.5 * (K + H), K, 0.5 * (E + K), E, 0.5 * E, zero], axis=-2)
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

    te = np.stack((
        R1b + f[..., 6, :],
        E + 0.5 * R1b + 0.5 * R2ab + f[..., 4, :],
        K + 0.5 * R2bb + 0.5 * R4b + f[..., 2, :],
        H + R4b + f[..., 0, :],
    ), axis=-2)
    le = np.stack((
        R3a,
        (sk.k_x * wing.l_arm)[..., None] * ex3 + R3a,
        0.5 * (K + R3a) + 0.5 * (K + R4a),
        H + R4a,
        te[..., 3, :],
    ), axis=-2)
    return le, te
