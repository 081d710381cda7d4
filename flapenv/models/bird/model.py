"""Longitudinal flapping-bird model: vector field, loads, geometry and stability matrix.

State x = (u, w, q, theta): body-axis forward and downward velocity [m/s], pitch rate [rad/s]
(nose-up positive), pitch angle [rad] (spec §2-3). Time t [s] sets the wing phase.
"""

from __future__ import annotations

import functools
import math
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from .aero import Frame, FrameCache, FrameStack, loads_batch
from .lifting_line import WingGeometry
from .params import JACOBIAN_MODES, AeroParams, BirdParams

__all__ = [
    "BirdModel",
    "BirdGeometry",
    "get_model",
    "vector_field",
    "jacobian",
    "loads",
    "fixed_frame_velocities",
    "wing_to_body",
]

_FRAME_CACHES: OrderedDict = OrderedDict()
_MAX_SHARED_CACHES = 8


def _shared_cache(p: BirdParams, maxsize: int) -> FrameCache:
    """Frame cache shared by all parameter sets with the same wing, gait, discretisation, lift
    slope and circulation mode (frames do not depend on the body, the shoulder offset, the
    parity tolerance or the Jacobian method)."""
    aero = AeroParams(lift_slope=p.aero.lift_slope, circulation=p.aero.circulation)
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


class BirdModel:
    """Longitudinal bird model with cached time-only geometry and batched state evaluation.

    Parameters
    ----------
    params : BirdParams, optional
        Defaults to ``BirdParams()`` (A_sx = 42 deg, direct circulation, analytic Jacobian).
    cache_size : int
        Maximum number of time instants kept in the (shared) frame cache. One full reference
        limit-cycle solve visits ~600 distinct times.

    Notes
    -----
    All public methods take ``t`` as a float or an array broadcastable to ``x.shape[:-1]`` and
    ``x`` of shape (..., 4); they are vectorised over the batch. Distinct times are grouped, and
    each group costs one frame lookup (or build) plus one batched state evaluation.
    Methods ``f``/``dfdx`` accept and ignore a third argument ``p`` so that the bound methods
    satisfy the project's ``f(t, x, p)`` convention.
    """

    def __init__(self, params: BirdParams | None = None, cache_size: int = 2048):
        if params is None:
            params = BirdParams()
        if not isinstance(params, BirdParams):
            raise TypeError(f"params must be a BirdParams, got {type(params).__name__}")
        if isinstance(cache_size, bool) or not isinstance(cache_size, int) or cache_size < 1:
            raise ValueError(f"cache_size must be a positive int, got {cache_size!r}")
        self.params = params
        self._cache_size = cache_size
        self._frames = _shared_cache(params, cache_size)
        b = params.body
        self._m, self._I, self._g, self._rho = b.mass, b.I_yy, b.g, b.rho
        self._rz = params.r_sh_z

    # ------------------------------------------------------------------ internals
    def __reduce__(self):
        # pickle the parameters only; the frame cache is rebuilt on demand in the new process
        return (BirdModel, (self.params, self._cache_size))

    def __repr__(self):
        return f"BirdModel(A_sx={self.params.amplitude_deg:g} deg, SM={self.params.SM:g}, " \
               f"circulation={self.params.aero.circulation!r})"

    def frame(self, t: float) -> Frame:
        """Cached time-only data at ``t`` (built on first use)."""
        t = float(t)
        if not math.isfinite(t):
            raise ValueError(f"t must be finite, got {t!r}")
        return self._frames(t)

    def prefetch(self, times) -> int:
        """Build the frames of all ``times`` not yet cached in one vectorised pass.

        Optional (frames are built on demand), but ~20x cheaper per instant than on-demand builds
        when a solver knows its time grid. Returns the number of frames built.
        """
        t = np.asarray(times, dtype=float)
        if not np.all(np.isfinite(t)):
            raise ValueError("times must be finite")
        return self._frames.prefetch(t)

    def cache_info(self) -> dict:
        """Frame-cache statistics (size, maxsize, hits, misses)."""
        return self._frames.info()

    def clear_cache(self) -> None:
        self._frames.clear()

    @staticmethod
    def _check_x(x):
        x = np.asarray(x, dtype=float)
        if x.ndim == 0 or x.shape[-1] != 4:
            raise ValueError(f"x must have shape (..., 4) = (u, w, q, theta), got {x.shape}")
        return x

    def _grouped(self, t, X, kernel):
        """Apply ``kernel(frame, X_group) -> tuple of arrays`` per distinct time."""
        t_arr = np.asarray(t, dtype=float)
        if t_arr.ndim == 0:
            return kernel(self.frame(float(t_arr)), X)
        try:
            tb = np.broadcast_to(t_arr, X.shape[:-1]).reshape(-1)
        except ValueError:
            raise ValueError(
                f"t with shape {t_arr.shape} is not broadcastable to x.shape[:-1] = "
                f"{X.shape[:-1]}") from None
        Xf = X.reshape(-1, 4)
        ut, inv = np.unique(tb, return_inverse=True)
        if not np.all(np.isfinite(ut)):
            raise ValueError("t must be finite")
        if len(ut) > 1:
            fc = self._frames
            missing = [tk for tk in ut.tolist() if tk not in fc]
            if missing:
                fc.prefetch(missing)  # one vectorised build for all missing instants
        if len(ut) <= 1:  # one instant (or an empty batch)
            res = kernel(self.frame(float(ut[0]) if len(ut) else 0.0), Xf)
            return tuple(r.reshape(X.shape[:-1] + r.shape[1:]) for r in res)
        if len(Xf) <= 4 * len(ut):
            # few states per instant: gather per-state frame data, one vectorised kernel call
            fs = FrameStack([self._frames(t) for t in ut.tolist()], inv.reshape(-1))
            res = kernel(fs, Xf)
            return tuple(r.reshape(X.shape[:-1] + r.shape[1:]) for r in res)
        order = np.argsort(inv, kind="stable")
        bounds = np.searchsorted(inv[order], np.arange(len(ut) + 1))
        outs = None
        for k, tk in enumerate(ut):
            idx = order[bounds[k]:bounds[k + 1]]
            res = kernel(self.frame(float(tk)), Xf[idx])
            if outs is None:
                outs = tuple(np.empty((len(Xf),) + r.shape[1:]) for r in res)
            for o, r in zip(outs, res):
                o[idx] = r
        return tuple(o.reshape(X.shape[:-1] + o.shape[1:]) for o in outs)

    def _wing_loads(self, fr, X, derivative=False):
        Xf = X.reshape(-1, 4)
        L, dL, _ = loads_batch(fr, Xf, self._rz, self._rho, self.params.aero, derivative)
        sh = X.shape[:-1]
        if derivative:
            return L.reshape(sh + (3,)), dL.reshape(sh + (3, 3))
        return (L.reshape(sh + (3,)),)

    @staticmethod
    def _to_body(Lw):
        """(F_yw, F_zw, M_xw) -> (F_x', F_z', M_y')."""
        out = np.empty_like(Lw)
        out[..., 0] = -Lw[..., 1]
        out[..., 1] = -Lw[..., 0]
        out[..., 2] = Lw[..., 2]
        return out

    def _rhs(self, x, Lb):
        u, w, q, th = x[..., 0], x[..., 1], x[..., 2], x[..., 3]
        m, g = self._m, self._g
        dx = np.empty(x.shape)
        dx[..., 0] = -q * w - g * np.sin(th) + Lb[..., 0] / m
        dx[..., 1] = q * u + g * np.cos(th) + Lb[..., 1] / m
        dx[..., 2] = Lb[..., 2] / self._I
        dx[..., 3] = q
        return dx

    # ------------------------------------------------------------------ public API
    def loads(self, t, x) -> np.ndarray:
        """Body-axis aerodynamic loads (F_x' [N] forward, F_z' [N] down, M_y' [N m] nose-up).

        Returns an array of shape x.shape[:-1] + (3,). The loads do not depend on theta.
        """
        x = self._check_x(x)
        (Lw,) = self._grouped(t, x, lambda fr, X: self._wing_loads(fr, X))
        return self._to_body(Lw)

    def load_derivatives(self, t, x):
        """Loads and their exact derivatives w.r.t. (u, w, q).

        Returns
        -------
        L : ndarray (..., 3)
            (F_x', F_z', M_y').
        dL : ndarray (..., 3, 3)
            dL[..., i, j] = dL_i / d(u, w, q)_j.
        """
        x = self._check_x(x)
        Lw, dLw = self._grouped(t, x, lambda fr, X: self._wing_loads(fr, X, True))
        dL = np.empty_like(dLw)
        dL[..., 0, :] = -dLw[..., 1, :]
        dL[..., 1, :] = -dLw[..., 0, :]
        dL[..., 2, :] = dLw[..., 2, :]
        return self._to_body(Lw), dL

    def f(self, t, x, p=None) -> np.ndarray:
        """State derivative dx/dt (spec §3), shape of ``x``. ``p`` is ignored."""
        x = self._check_x(x)
        (Lw,) = self._grouped(t, x, lambda fr, X: self._wing_loads(fr, X))
        return self._rhs(x, self._to_body(Lw))

    __call__ = f

    def details(self, t: float, x) -> dict:
        """Per-element intermediate quantities at one time for states x (N, 4) (diagnostics)."""
        x = self._check_x(x)
        X = x.reshape(-1, 4)
        fr = self.frame(t)
        L, _, info = loads_batch(fr, X, self._rz, self._rho, self.params.aero, details=True)
        info["loads_body"] = self._to_body(L)
        return info

    def _jac_from_derivatives(self, x, dL):
        """Assemble the stability matrix from body-load derivatives (spec §11 / paper eq. 22)."""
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

    def dfdx(self, t, x, p=None, *, mode: str | None = None) -> np.ndarray:
        """Stability matrix A = df/dx, shape x.shape[:-1] + (4, 4), A[..., i, j] = df_i/dx_j.

        Parameters
        ----------
        mode : {"analytic", "central", "parity"}, optional
            Overrides ``params.aero.jacobian``. ``"analytic"``: exact forward-mode derivative of
            the loads (one batched evaluation). ``"central"``: central differences with absolute
            steps ``fd_step*(1 + |x_j|)`` (six stencil states per input, one batched call per
            time). ``"parity"``: the authors' forward differences with relative steps 1e-3 x_j
            (raises ValueError if u, w or q is exactly 0).
        """
        mode = self.params.aero.jacobian if mode is None else mode
        if mode not in JACOBIAN_MODES:
            raise ValueError(f"mode must be one of {JACOBIAN_MODES}, got {mode!r}")
        x = self._check_x(x)
        if mode == "analytic":
            _, dL = self.load_derivatives(t, x)
            return self._jac_from_derivatives(x, dL)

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

    def f_and_dfdx(self, t, x, p=None):
        """(dx/dt, df/dx) from one batched evaluation (analytic Jacobian); ``p`` is ignored.

        Cheaper than separate :meth:`f` and :meth:`dfdx` calls when both are needed, e.g. in the
        variational equations of a monodromy computation.
        """
        x = self._check_x(x)
        Lb, dL = self.load_derivatives(t, x)
        return self._rhs(x, Lb), self._jac_from_derivatives(x, dL)

    def geometry(self, t: float) -> BirdGeometry:
        """Geometry at time ``t`` (see :class:`BirdGeometry`)."""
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

    @property
    def period(self) -> float:
        """Flapping period T [s]."""
        return self.params.period


# ---------------------------------------------------------------------------------------------
# module-level uniform interface  f(t, x, p) / dfdx(t, x, p)
# ---------------------------------------------------------------------------------------------
@functools.lru_cache(maxsize=32)
def _model_for(p: BirdParams) -> BirdModel:
    return BirdModel(p)


def get_model(p=None) -> BirdModel:
    """Model for ``p`` (None -> defaults; a BirdParams -> cached model; a BirdModel -> itself)."""
    if p is None:
        return _model_for(BirdParams())
    if isinstance(p, BirdModel):
        return p
    if isinstance(p, BirdParams):
        return _model_for(p)
    raise TypeError(f"p must be None, a BirdParams or a BirdModel, got {type(p).__name__}")


def vector_field(t, x, p=None) -> np.ndarray:
    """dx/dt of the bird model with parameters ``p`` (project vector-field convention)."""
    return get_model(p).f(t, x)


def jacobian(t, x, p=None) -> np.ndarray:
    """Stability matrix df/dx (..., 4, 4) with parameters ``p``."""
    return get_model(p).dfdx(t, x)


def loads(t, x, p=None) -> np.ndarray:
    """Body-axis loads (F_x', F_z', M_y') with parameters ``p``."""
    return get_model(p).loads(t, x)
