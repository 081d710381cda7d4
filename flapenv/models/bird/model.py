"""Longitudinal flapping-bird model: vector field, loads, geometry and stability matrix.

State x = (u, w, q, theta): body-axis forward and downward velocity [m/s], pitch rate [rad/s]
(nose-up positive), pitch angle [rad] (spec §2-3). Time t [s] sets the wing phase.

:class:`BirdModel` is the :class:`~flapenv.models.bird.BirdFlier` for the studies at arbitrary
float times (shooting, Floquet, sweeps): its shape tables are cached per exact float time and
shared across parameter sets (``prefetch`` a known grid), with geometry and diagnostics.
"""

from __future__ import annotations

import functools
import math
import warnings
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from ..protocol import check_state
from . import kernel as _k
from .actuated import BirdFlier
from .aero import Frame, FrameCache
from .lifting_line import WingGeometry
from .params import JACOBIAN_MODES, AeroParams, BirdParams
from .tables import ShapeTables, shared_tables

__all__ = [
    "BirdModel",
    "BirdGeometry",
    "get_model",
    "fixed_frame_velocities",
    "wing_to_body",
]

_FRAME_CACHES: OrderedDict = OrderedDict()
_MAX_SHARED_CACHES = 8


def _shared_geometry(p: BirdParams, maxsize: int = 256) -> FrameCache:
    """Geometry-frame cache (:meth:`BirdModel.geometry`) shared by all parameter sets with the
    same wing, gait, discretisation and lift slope."""
    aero = AeroParams(lift_slope=p.aero.lift_slope)
    key = (p.wing, p.gait, p.disc, aero, maxsize)
    fc = _FRAME_CACHES.get(key)
    if fc is None:
        fc = FrameCache(p.wing, p.gait, p.disc, aero, maxsize=maxsize)
        _FRAME_CACHES[key] = fc
        if len(_FRAME_CACHES) > _MAX_SHARED_CACHES:
            _FRAME_CACHES.popitem(last=False)
    else:
        _FRAME_CACHES.move_to_end(key)
    return fc


def wing_to_body(points, r_sh_z: float = 0.0) -> np.ndarray:
    """Convert wing-frame points (..., 3) relative to the shoulder to body axes relative to G.

    x' = -z_w, y' = x_w, z' = -y_w (spec §2); the shoulder is at (0, 0, r_sh_z) in W.
    """
    p = np.asarray(points, dtype=float)
    z = p[..., 2] + r_sh_z
    return np.stack((-z, p[..., 0], -p[..., 1]), axis=-1)


def fixed_frame_velocities(x):
    """Fixed-frame velocities (U_ff, W_ff) of states x (..., 4) (spec §13.2).

    U_ff = u cos(theta) + w sin(theta) (horizontal, forward), W_ff = u sin(theta) - w cos(theta)
    (vertical, positive up).
    """
    x = np.asarray(x, dtype=float)
    if x.shape[-1:] != (4,):
        raise ValueError(f"x must have shape (..., 4), got {x.shape}")
    u, w, th = x[..., 0], x[..., 1], x[..., 3]
    c, s = np.cos(th), np.sin(th)
    return u * c + w * s, u * s - w * c


@dataclass(frozen=True)
class BirdGeometry:
    """Geometry of the bird at one instant (for plotting, rendering and tests).

    Wing-frame coordinates (x_w span right, y_w up, z_w back). Right-wing quantities have the
    right shoulder as origin; merged-line quantities include the +-b_half body offsets (origin
    midway between the shoulders, on the shoulder line). Add ``r_sh`` for positions relative to
    G, or use :func:`wing_to_body`.

    Attributes
    ----------
    t : float
    wing : WingGeometry
        Full right-wing construction (edges, resampled edges, lifting line, chords, normals,
        skeleton and feathers, merged 33-point line).
    centres, junctions : ndarray (16, 3), (17, 3)
    chord, chat, normal, ell, ds, v_kin : ndarray
        Element quantities (see :class:`flapenv.models.bird.aero.Frame`).
    r : ndarray (16, 3)
        Lever arms of the element centres from G.
    r_sh : ndarray (3,)
        Shoulder position relative to G.
    K, Gx, Gy, Bmat : ndarray
        Influence matrices of §8.
    """

    t: float
    wing: WingGeometry
    centres: np.ndarray
    junctions: np.ndarray
    chord: np.ndarray
    chat: np.ndarray
    normal: np.ndarray
    ell: np.ndarray
    ds: np.ndarray
    v_kin: np.ndarray
    r: np.ndarray
    r_sh: np.ndarray
    K: np.ndarray
    Gx: np.ndarray
    Gy: np.ndarray
    Bmat: np.ndarray
    half_ca0: np.ndarray

    @property
    def leading_edge(self):
        """Right-wing leading edge polyline (5, 3)."""
        return self.wing.le

    @property
    def trailing_edge(self):
        """Right-wing trailing edge polyline (4, 3)."""
        return self.wing.te

    @property
    def lifting_line(self):
        """Right-wing lifting line (16, 3), shoulder origin."""
        return self.wing.line

    @property
    def merged_line(self):
        """Merged left-tip-to-right-tip line (33, 3) with body offsets."""
        return self.wing.merged

    @property
    def system_matrix(self):
        """I + D K B."""
        return np.eye(len(self.chord)) + self.half_ca0[:, None] * (self.K @ self.Bmat)


class BirdModel(BirdFlier):
    """The :class:`BirdFlier` configured for the studies: no time grid, shape tables cached per
    exact float time and shared across parameter sets, plus diagnostics (geometry, per-element
    details, load derivatives) and the stability-matrix modes of ``params.aero.jacobian``.

    It is a :class:`~flapenv.models.protocol.Flier` like every flier (``f``, ``f_and_dfdx``,
    ``advance``, inputs u = (A_sx [rad], r_sh_z [m]) defaulting to the parameter set's own);
    generic numerics take it through :class:`~flapenv.models.protocol.FlierField`.

    Parameters
    ----------
    params : BirdParams, optional
        Defaults to ``BirdParams()`` (A_sx = 42 deg, direct circulation, analytic Jacobian).
        ``aero.circulation = "parity"`` runs the authors' relaxed iteration in the same kernel.
    cache_size : int
        Maximum number of time instants kept in the (shared) shape-table cache. One full
        reference limit-cycle solve visits ~600 distinct times.

    Notes
    -----
    All public methods take ``t`` as a float or an array broadcastable to ``x.shape[:-1]`` and
    ``x`` of shape (..., 4); they are vectorised over the batch (one compiled call). The shape
    tables (what depends only on time and gait, :mod:`.tables`) are cached per exact float time
    and shared by every parameter set with the same wing, gait up to the flapping amplitude,
    discretisation and lift slope (e.g. all points of an amplitude or stability-margin sweep).
    """

    def __init__(self, params: BirdParams | None = None, cache_size: int = 2048):
        if params is None:
            params = BirdParams()
        if not isinstance(params, BirdParams):
            raise TypeError(f"params must be a BirdParams, got {type(params).__name__}")
        super().__init__(params, n_grid=None, cache_size=cache_size)
        self._frames = _shared_geometry(params)
        self._A = params.gait.shoulder_z.amplitude
        b = params.body
        self._m, self._I, self._g = b.mass, b.I_yy, b.g
        self._rz = params.r_sh_z

    # ------------------------------------------------------------------ internals
    @staticmethod
    def _make_tables(params, cache_size) -> ShapeTables:
        return shared_tables(params, cache_size)  # shared with other parameter sets: never a grid

    def __reduce__(self):
        # pickle the parameters only; the tables are rebuilt on demand in the new process
        return (BirdModel, (self.params, self._cache_size))

    def __repr__(self):
        return f"BirdModel(A_sx={self.params.amplitude_deg:g} deg, SM={self.params.SM:g}, " \
               f"circulation={self.params.aero.circulation!r})"

    def set_grid(self, t0: float, n_grid: int, *, build: bool = True) -> None:
        """Not available: the tables are shared with other parameter sets (use a
        :class:`BirdFlier` for a grid)."""
        raise ValueError("a BirdModel has no time grid (its tables are shared); use BirdFlier(n_grid=...)")

    def frame(self, t: float) -> Frame:
        """Cached geometry frame at ``t`` (full merged line, numpy; see :meth:`geometry`)."""
        t = float(t)
        if not math.isfinite(t):
            raise ValueError(f"t must be finite, got {t!r}")
        return self._frames(t)

    def prefetch(self, times) -> int:
        """Build the shape tables of all ``times`` not yet cached in one vectorised pass.

        Optional (tables are built on demand), but much cheaper per instant than on-demand
        builds when a solver knows its time grid. Returns the number of instants built.
        """
        t = np.asarray(times, dtype=float)
        if not np.all(np.isfinite(t)):
            raise ValueError("times must be finite")
        return self._tables.prefetch(t)

    def clear_cache(self) -> None:
        self._tables.clear()
        self._frames.clear()

    # ------------------------------------------------------------------ diagnostics
    def load_derivatives(self, t, x):
        """Loads and their exact derivatives w.r.t. (u, w, q).

        Returns
        -------
        L : ndarray (..., 3)
            (F_x', F_z', M_y').
        dL : ndarray (..., 3, 3)
            dL[..., i, j] = dL_i / d(u, w, q)_j.
        """
        bs, _, L, _, dL = self._eval(t, x, None, None, None, True)
        return L.reshape(bs + (3,)), dL.reshape(bs + (3, 3))

    def details(self, t: float, x) -> dict:
        """Per-element intermediate quantities at one time for states x (N, 4) (diagnostics).

        Element arrays are over the 16 elements of the merged line (left tip to right tip; the
        kernel computes the right wing, the left wing is its mirror image): ``V`` (N, 16, 3)
        relative air velocity, ``U`` profile speed, ``alpha`` geometric angle of attack,
        ``gamma`` circulation, ``v_induced`` (N, 16, 3), ``F_elements`` (N, 16, 3) element forces
        (W frame), ``Fx_w`` (N,) spanwise total, ``passes`` (N,) parity iteration passes (None in
        direct mode), ``lever_arm`` (16, 3) from G, ``loads_body`` (N, 3).
        """
        x = check_state(x, 4, self.state_names)
        X = _k.as_arg(x.reshape(-1, 4))
        tf = float(t)
        if not math.isfinite(tf):
            raise ValueError(f"t must be finite, got {tf!r}")
        s = int(self._tables.slots(np.array([tf]))[0])
        tab = self._tables.arrays
        h = tab[3].shape[1]
        N = len(X)
        det = np.empty((N, _k.N_DETAILS, h))
        L = np.empty((N, 3))
        passes = np.empty(N, dtype=np.int64)
        _k.details_batch(tab, self._par, s, self._A, self._rz, X, det, L, passes)
        V = np.empty((3, tab[0].shape[2]))
        Co = np.empty((3, h))
        _k.right_wing_batch(tab, self._par, s, self._A, V, Co)
        rows = dict(zip(_k.DETAIL_ROWS, np.moveaxis(det, 1, 0)))
        sx = np.array([-1.0, 1.0, 1.0])  # mirror image of a W-frame vector (left wing)

        def line(right, vector=False):  # (N, h[, 3]) right wing -> merged line (N, 2h[, 3])
            left = right[:, ::-1] * (sx if vector else 1.0)
            return np.concatenate((left, right), axis=1)

        def vec(*names):
            return np.stack([rows[k] for k in names], axis=-1)

        zeros = np.zeros((N, h))
        C = V[:, 0:2 * h:2].T  # right centres, shoulder origin
        arm = np.stack((C[:, 0] + self.params.wing.b_half, C[:, 1], C[:, 2] + self._rz), axis=-1)
        F = line(vec("F_x", "F_y", "F_z"), True)
        return {
            "V": line(vec("V_x", "V_y", "V_z"), True), "U": line(rows["U"]),
            "alpha": line(rows["alpha"]), "gamma": line(rows["gamma"]),
            "v_induced": line(np.stack((rows["v_x"], rows["v_y"], zeros), axis=-1), True),
            "F_elements": F, "Fx_w": F[..., 0].sum(axis=1),
            "passes": passes if self.params.aero.circulation == "parity" else None,
            "lever_arm": line(arm[None], True)[0], "loads_body": L,
        }

    def _jac_from_derivatives(self, x, dL):
        """Assemble the stability matrix from body-load derivatives (spec §11 / paper eq. 22);
        the same assembly as the kernel's, for the finite-difference modes."""
        u, w, q, th = x[..., 0], x[..., 1], x[..., 2], x[..., 3]
        m, I, g = self._m, self._I, self._g
        J = np.zeros(x.shape[:-1] + (4, 4))
        J[..., 0, 0:3] = dL[..., 0, :] / m
        J[..., 0, 1] -= q
        J[..., 0, 2] -= w
        J[..., 0, 3] = -g * np.cos(th)
        J[..., 1, 0:3] = dL[..., 1, :] / m
        J[..., 1, 0] += q
        J[..., 1, 2] += u
        J[..., 1, 3] = -g * np.sin(th)  # correct sign (paper eq. 22 prints +g sin theta)
        J[..., 2, 0:3] = dL[..., 2, :] / I
        J[..., 3, 2] = 1.0
        return J

    def dfdx(self, t, x, u=None, *, wind=None, mods=None, mode: str | None = None) -> np.ndarray:
        """Stability matrix A = df/dx, shape x.shape[:-1] + (4, 4), A[..., i, j] = df_i/dx_j.

        Parameters
        ----------
        u, wind, mods
            As in :meth:`f`; the difference modes take only the parameter set's own inputs
            (``u``, ``wind`` and ``mods`` None).
        mode : {"analytic", "central", "parity"}, optional
            Overrides ``params.aero.jacobian``. ``"analytic"``: exact forward-mode derivative of
            the loads (the kernel's tangents, one batched evaluation). ``"central"``: central
            differences with absolute steps ``fd_step*(1 + |x_j|)`` (six stencil states per
            input, one batched call). ``"parity"``: the authors' forward differences with
            relative steps 1e-3 x_j (raises ValueError if u, w or q is exactly 0).
        """
        mode = self.params.aero.jacobian if mode is None else mode
        if mode not in JACOBIAN_MODES:
            raise ValueError(f"mode must be one of {JACOBIAN_MODES}, got {mode!r}")
        if mode == "analytic":
            return super().f_and_dfdx(t, x, u, wind=wind, mods=mods)[1]
        if u is not None or wind is not None or mods is not None:
            raise ValueError(f"jacobian mode {mode!r} takes the parameter set's own inputs only "
                             "(u, wind and mods None)")
        x = check_state(x, 4, self.state_names)

        sh = x.shape[:-1]
        if mode == "central":
            h = self.params.aero.fd_step * (1.0 + np.abs(x[..., :3]))
            xs = [x]
            for j in range(3):
                for sgn in (1.0, -1.0):
                    xp = x.copy()
                    xp[..., j] += sgn * h[..., j]
                    xs.append(xp)
            stack = np.stack(xs, axis=0)  # (7, ..., 4)
            tt = np.broadcast_to(np.asarray(t, dtype=float), sh)
            Ls = self.loads(np.broadcast_to(tt, stack.shape[:-1]), stack)
            dL = np.empty(sh + (3, 3))
            for j in range(3):
                step = stack[1 + 2 * j][..., j] - stack[2 + 2 * j][..., j]
                dL[..., :, j] = (Ls[1 + 2 * j] - Ls[2 + 2 * j]) / step[..., None]
            return self._jac_from_derivatives(x, dL)

        # parity: one-sided relative steps (spec §11)
        comp = x[..., :3]
        for j, name in enumerate("uwq"):
            if np.any(comp[..., j] == 0.0):
                raise ValueError(
                    f"jacobian mode 'parity' uses relative steps 1e-3*{name}; state component "
                    f"{name} must be nonzero")
        h = 1e-3 * comp
        xs = [x]
        for j in range(3):
            xp = x.copy()
            xp[..., j] = x[..., j] + h[..., j]
            xs.append(xp)
        stack = np.stack(xs, axis=0)
        tt = np.broadcast_to(np.asarray(t, dtype=float), sh)
        Ls = self.loads(np.broadcast_to(tt, stack.shape[:-1]), stack)
        dL = np.empty(sh + (3, 3))
        for j in range(3):
            dL[..., :, j] = (Ls[1 + j] - Ls[0]) / h[..., j, None]
        return self._jac_from_derivatives(x, dL)

    def f_and_dfdx(self, t, x, u=None, *, wind=None, mods=None):
        """(dx/dt, df/dx) with the stability matrix of ``params.aero.jacobian``: one batched
        kernel evaluation for ``"analytic"``; for the difference modes (the authors' code)
        :meth:`f` and :meth:`dfdx` (parameter set's own inputs only)."""
        if self.params.aero.jacobian == "analytic":
            return super().f_and_dfdx(t, x, u, wind=wind, mods=mods)
        return self.f(t, x, u, wind=wind, mods=mods), self.dfdx(t, x, u, wind=wind, mods=mods)

    def geometry(self, t: float) -> BirdGeometry:
        """Geometry at time ``t`` (see :class:`BirdGeometry`; full-gait numpy construction)."""
        fr = self.frame(t)
        r_sh = np.array([0.0, 0.0, self._rz])
        return BirdGeometry(
            t=fr.t, wing=fr.wing, centres=fr.centres, junctions=fr.junctions, chord=fr.chord,
            chat=fr.chat, normal=fr.normal, ell=fr.ell, ds=fr.ds, v_kin=fr.v_kin,
            r=fr.centres + r_sh, r_sh=r_sh, K=fr.K, Gx=fr.Gx, Gy=fr.Gy, Bmat=fr.Bmat,
            half_ca0=fr.half_ca0,
        )

    @staticmethod
    def fixed_frame_velocities(x):
        """(U_ff, W_ff) of states x (..., 4); see :func:`fixed_frame_velocities`."""
        return fixed_frame_velocities(x)


# ---------------------------------------------------------------------------------------------
# one cached model per parameter set (the studies' continuation builds one per step)
# ---------------------------------------------------------------------------------------------
@functools.lru_cache(maxsize=32)
def _model_for(p: BirdParams) -> BirdModel:
    return BirdModel(p)


def get_model(p=None) -> BirdModel:
    """The cached :class:`BirdModel` of ``p`` (None: the defaults; a BirdModel: itself)."""
    if p is None:
        return _model_for(BirdParams())
    if isinstance(p, BirdModel):
        return p
    if isinstance(p, BirdParams):
        return _model_for(p)
    raise TypeError(f"p must be None, a BirdParams or a BirdModel, got {type(p).__name__}")


_DEPRECATED = {"vector_field": "f", "jacobian": "dfdx", "loads": "loads"}


def __getattr__(name):
    # the former f(t, x, p) functions: the flier's methods through FlierField instead
    if name not in _DEPRECATED:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    warnings.warn(f"flapenv.models.bird.{name} is deprecated; use get_model(p).{_DEPRECATED[name]} "
                  "or flapenv.models.protocol.FlierField", DeprecationWarning, stacklevel=2)
    method = _DEPRECATED[name]
    return lambda t, x, p=None: getattr(get_model(p), method)(t, x)
