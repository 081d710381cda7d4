"""The bird as a :class:`~flapenv.models.protocol.Flier`: per-member flapping amplitude and
shoulder offset (the inputs), wind and mass/inertia scales, batched, with the environments'
fixed-step RK4 loop in compiled code.

Physics: the compiled kernel of :mod:`.kernel` (the same one :class:`BirdModel` runs) on the
shape tables of :mod:`.tables`. Inputs ``u = (A_sx, r_sh_z)``: the shoulder flapping amplitude
A_sx [rad] (in (0, pi/2); the paper's degree values only in the docs and
:meth:`BirdParams.with_amplitude`) and the shoulder z_w offset from the CG r_sh_z [m] (z_w
points backward: negative = shoulder ahead of the CG; |r_sh_z| <= 0.2).

Time grid. The environments step on a uniform grid t_j = t0 + j h (``n_grid`` steps per period,
h = T / n_grid); an RK4 step also needs the half steps, so :meth:`BirdFlier.set_grid` tabulates
the shape at t0 + i h/2, i = 0..2 n_grid - 1, once, and a member at grid index k uses the slots
2k, 2k+1, 2k+1, 2k+2 (mod 2 n_grid) — by index, never by float time. :meth:`BirdFlier.advance`
maps its start times to grid indices (round((t - t0)/(h/2)), accepted within 1e-7 of a half
step, i.e. float round-off of any grid arithmetic) and falls back to a float-time-keyed table
cache for off-grid times or another step size; :meth:`BirdFlier.f` does the same per time.

Wind (inertial, W_x forward-horizontal, W_z down [m/s], uniform around the bird): the loads are
those at the air-relative velocity (u - W_x', w - W_z', q), W' = :func:`body_wind`; the state
(u, w) stays the inertial velocity in body axes. Mods: ``mass_scale`` and ``inertia_scale``
multiply m and I_yy; they scale only the aerodynamic accelerations F/m and M/I_yy.
"""

from __future__ import annotations

import math

import numpy as np

from .._threads import for_blocks, n_blocks, resolve_threads
from ..protocol import AdvanceResult, Mods, as_mods, check_state, count, rk4_advance_wind
from . import kernel as _k
from .kernel import body_wind
from .params import BirdParams
from .tables import ShapeTables

__all__ = ["BirdFlier", "body_wind", "A_SX_RANGE", "R_SH_Z_MAX"]

#: Open interval of admissible flapping amplitudes A_sx [rad].
A_SX_RANGE = (0.0, 0.5 * math.pi)
#: Admissible |r_sh_z| [m] (closed interval [-R_SH_Z_MAX, R_SH_Z_MAX]).
R_SH_Z_MAX = 0.2
#: Times within this fraction of a half step of a half-grid node are that node.
GRID_RTOL = 1e-7

_NO_WIND = np.zeros((1, 2))
_NO_WIND3 = np.zeros((1, 1, 2))


def _broadcast(a, shape):
    """np.broadcast_to without the call when the shape already fits (the common case)."""
    return a if a.shape == shape else np.broadcast_to(a, shape)


def _pairs(name, value, layout, bs, N):
    """``value`` (..., 2) broadcast to the batch shape ``bs`` as an (N, 2) array."""
    a = np.asarray(value, dtype=float)
    if a.ndim == 0 or a.shape[-1] != 2:
        raise ValueError(f"{name} must have shape (..., 2) = {layout}, got {a.shape}")
    try:
        return _broadcast(a, bs + (2,)).reshape(N, 2)
    except ValueError:
        raise ValueError(f"{name} with shape {a.shape} is not broadcastable to "
                         f"x.shape[:-1] + (2,) = {bs + (2,)}") from None


def _positive_int(name, v, minimum=1):
    return count(name, v, minimum)


class BirdFlier:
    """The longitudinal bird (Ducci et al. 2021) as a batched :class:`Flier`.

    Parameters
    ----------
    params : BirdParams, optional
        Everything but the inputs (default ``BirdParams()``); its own amplitude and shoulder
        offset are :attr:`u_nominal`. ``aero.circulation = "parity"`` runs the authors' relaxed
        iteration in the same kernel.
    n_grid : int or None
        RK4 steps per period of the environments' time grid (default 160; None: no grid, every
        time goes through the float-time cache). The grid tables are built on first use.
    t0 : float
        Start of the grid [s].
    cache_size : int
        Capacity of the float-time table cache (off-grid times).

    Attributes
    ----------
    name, state_names, input_names : the :class:`Flier` descriptors.
    params : BirdParams
    """

    name = "bird"
    state_names = ("u", "w", "q", "theta")
    input_names = ("A_sx", "r_sh_z")

    def __init__(self, params: BirdParams | None = None, *, n_grid: int | None = 160,
                 t0: float = 0.0, cache_size: int = 1024):
        if params is None:
            params = BirdParams()
        if not isinstance(params, BirdParams):
            raise TypeError(f"params must be a BirdParams or None, got {type(params).__name__}")
        if params.disc.n_ll % 2:
            raise ValueError(f"params.disc.n_ll must be even (centres and junctions alternate, "
                             f"spec §6.4), got {params.disc.n_ll}")
        self.params = params
        self._cache_size = _positive_int("cache_size", cache_size)
        self._tables = self._make_tables(params, self._cache_size)
        self._par = _k.pack_params(params)
        self._u0 = np.array([params.gait.shoulder_z.amplitude, params.r_sh_z])
        self._grid = None  # (t0, h, n_grid) requested
        self._grid_built = False
        if n_grid is not None:
            self.set_grid(t0, n_grid, build=False)

    @staticmethod
    def _make_tables(params, cache_size):
        return ShapeTables(params, cache_size)

    def __reduce__(self):
        g = self._grid
        return (_rebuild, (self.params, None if g is None else g[2],
                           0.0 if g is None else g[0], self._cache_size))

    def __repr__(self):
        g = "" if self._grid is None else f", n_grid={self._grid[2]}"
        return (f"BirdFlier(A_sx={math.degrees(self._u0[0]):g} deg, "
                f"r_sh_z={self._u0[1]:g} m{g})")

    # ------------------------------------------------------------------ descriptors
    @property
    def period(self) -> float:
        """Flapping period T [s]."""
        return self.params.period

    @property
    def u_nominal(self) -> np.ndarray:
        """(A_sx [rad], r_sh_z [m]) of the parameter set."""
        return self._u0.copy()

    @property
    def n_grid(self):
        """Grid steps per period (None without a grid)."""
        return None if self._grid is None else self._grid[2]

    @property
    def grid_step(self):
        """Grid step h = T / n_grid [s] (None without a grid)."""
        return None if self._grid is None else self._grid[1]

    @property
    def grid_times(self):
        """The grid t0 + j h, j = 0..n_grid-1 [s] (None without a grid)."""
        if self._grid is None:
            return None
        t0, h, n = self._grid
        return t0 + h * np.arange(n)

    # ------------------------------------------------------------------ tables
    def set_grid(self, t0: float, n_grid: int, *, build: bool = True) -> None:
        """Use the grid t_j = t0 + j T/n_grid: tabulate the shape at its nodes and half steps
        (2 n_grid instants, one vectorised build; ``build=False`` defers it to first use)."""
        n = _positive_int("n_grid", n_grid)
        t0 = float(t0)
        if not math.isfinite(t0):
            raise ValueError(f"t0 must be finite, got {t0!r}")
        self._grid = (t0, self.period / n, n)
        self._grid_built = False
        if build:
            self._build_grid()

    def _build_grid(self):
        t0, h, n = self._grid
        self._tables.set_grid(t0, 0.5 * h, 2 * n)
        self._grid_built = True

    def _half_index(self, t):
        """Half-grid indices of times ``t`` (array) or None if there is no grid or any is off."""
        if self._grid is None:
            return None
        t0, h, n = self._grid
        r = (t - t0) / (0.5 * h)
        i = np.rint(r)
        if not (np.abs(r - i) <= GRID_RTOL).all():
            return None
        if not self._grid_built:
            self._build_grid()
        return np.mod(i.astype(np.int64), 2 * n)

    def prefetch(self, times) -> int:
        """Build the float-time tables of ``times`` not yet cached (vectorised); returns count."""
        return self._tables.prefetch(times)

    def cache_info(self) -> dict:
        """Table statistics: float-time cache size/hits/misses, grid slots, instants built."""
        return self._tables.info()

    def _slots(self, t):
        """Table slots of the times ``t`` (flat array)."""
        if not np.isfinite(t).all():
            raise ValueError("t must be finite")
        idx = self._half_index(t)
        if idx is not None:
            return idx
        return self._tables.slots(t)

    # ------------------------------------------------------------------ input handling
    def _inputs(self, x, u, bs, N):
        """(A (N,), r_sh_z (N,)) validated."""
        if u is None:
            return np.full(N, self._u0[0]), np.full(N, self._u0[1])
        ua = _pairs("u", u, "(A_sx [rad], r_sh_z [m])", bs, N)
        A, rz = ua[:, 0], ua[:, 1]
        if not ((A > A_SX_RANGE[0]) & (A < A_SX_RANGE[1])).all():  # also rejects NaN
            raise ValueError(f"u[..., 0] = A_sx must be finite and in (0, pi/2) rad, got values "
                             f"in [{A.min():g}, {A.max():g}]")
        if not (np.abs(rz) <= R_SH_Z_MAX).all():
            raise ValueError(f"u[..., 1] = r_sh_z must be finite and in [-{R_SH_Z_MAX:g}, "
                             f"{R_SH_Z_MAX:g}] m, got values in [{rz.min():g}, {rz.max():g}]")
        return _k.as_arg(A), _k.as_arg(rz)

    @staticmethod
    def _mods(mods, bs, N):
        """(mass_scale (N,), inertia_scale (N,)) from Mods/dict/None, broadcast to ``bs``."""
        if mods is None:
            one = np.ones(N)
            return one, one
        if isinstance(mods, dict):
            unknown = set(mods) - {"mass_scale", "inertia_scale"}
            if unknown:
                raise ValueError(f"mods: unknown keys {sorted(unknown)}; allowed: mass_scale, "
                                 "inertia_scale")
            mods = Mods(**mods)
        if isinstance(mods, Mods):
            flat = {}
            for name in ("mass_scale", "inertia_scale"):
                v = np.asarray(getattr(mods, name), dtype=float)
                try:
                    flat[name] = _broadcast(v, bs).reshape(N)
                except ValueError:
                    raise ValueError(f"mods.{name} with shape {v.shape} is not broadcastable to "
                                     f"x.shape[:-1] = {bs}") from None
            mods = Mods(**flat)
        ms, Is = as_mods(mods, N)
        return _k.as_arg(ms), _k.as_arg(Is)

    @staticmethod
    def _wind(wind, bs, N):
        if wind is None:
            return _NO_WIND, False
        w = _pairs("wind", wind, "(W_x forward, W_z down)", bs, N)
        if not np.isfinite(w).all():
            raise ValueError("wind must be finite")
        return _k.as_arg(w), True

    @staticmethod
    def _times(t, bs, N, name="t"):
        ta = np.asarray(t, dtype=float)
        try:
            return np.ascontiguousarray(_broadcast(ta, bs).reshape(N))
        except ValueError:
            raise ValueError(f"{name} with shape {ta.shape} is not broadcastable to "
                             f"x.shape[:-1] = {bs}") from None

    def _eval(self, t, x, u, wind, mods, deriv):
        x = check_state(x, 4, self.state_names)
        bs = x.shape[:-1]
        N = math.prod(bs)
        X = _k.as_arg(x.reshape(N, 4))
        slots = _k.as_arg(self._slots(self._times(t, bs, N)), np.int64)
        A, rz = self._inputs(x, u, bs, N)
        W, has_wind = self._wind(wind, bs, N)
        ms, Is = self._mods(mods, bs, N)
        order = None
        if N > 4 and np.any(slots[1:] < slots[:-1]):
            # group equal slots (the kernel builds one geometry per run of equal slot and A_sx)
            order = np.argsort(slots, kind="stable")
            slots, X, A, rz, ms, Is = (a[order] for a in (slots, X, A, rz, ms, Is))
            if has_wind:
                W = W[order]
        F = np.empty((N, 4))
        L = np.empty((N, 3))
        J = np.empty((N if deriv else 1, 4, 4))
        dL = np.empty((N if deriv else 1, 3, 3))
        _k.f_batch(self._tables.arrays, self._par, slots, X, A, rz, ms, Is, W, has_wind, deriv,
                   F, J, L, dL)
        if order is not None:
            inv = np.empty_like(order)
            inv[order] = np.arange(N)
            F, L = F[inv], L[inv]
            if deriv:
                J, dL = J[inv], dL[inv]
        return bs, F, L, J, dL

    # ------------------------------------------------------------------ Flier API
    def f(self, t, x, u=None, *, wind=None, mods=None) -> np.ndarray:
        """State derivative dx/dt (spec §3), shape of ``x``.

        Parameters
        ----------
        t : float or array
            Time [s], broadcastable to ``x.shape[:-1]``.
        x : array (..., 4)
            States (u, w, q, theta): inertial velocity in body axes [m/s], pitch rate [rad/s],
            pitch angle [rad]. Non-finite members give non-finite derivatives.
        u : array (..., 2), optional
            Inputs (A_sx [rad] in (0, pi/2), r_sh_z [m] in [-0.2, 0.2]); None: :attr:`u_nominal`.
        wind : array (..., 2), optional
            Inertial wind (W_x forward, W_z down) [m/s].
        mods : Mods or dict, optional
            Multiplicative ``mass_scale`` and ``inertia_scale`` (> 0) per member.
        """
        bs, F, _, _, _ = self._eval(t, x, u, wind, mods, False)
        return F.reshape(bs + (4,))

    __call__ = f

    def f_and_dfdx(self, t, x, u=None, *, wind=None, mods=None):
        """(dx/dt (..., 4), df/dx (..., 4, 4)) from one kernel evaluation: the exact analytic
        stability matrix (spec §11), with the theta column a wind adds."""
        bs, F, _, J, _ = self._eval(t, x, u, wind, mods, True)
        return F.reshape(bs + (4,)), J.reshape(bs + (4, 4))

    def dfdx(self, t, x, u=None, *, wind=None, mods=None) -> np.ndarray:
        """df/dx (..., 4, 4) (see :meth:`f_and_dfdx`)."""
        return self.f_and_dfdx(t, x, u, wind=wind, mods=mods)[1]

    def loads(self, t, x, u=None, *, wind=None) -> np.ndarray:
        """Body-axis aerodynamic loads (F_x' [N] forward, F_z' [N] down, M_y' [N m] nose-up),
        shape ``x.shape[:-1] + (3,)`` (arguments as :meth:`f`)."""
        bs, _, L, _, _ = self._eval(t, x, u, wind, None, False)
        return L.reshape(bs + (3,))

    def advance(self, t0, x, u, h: float, n_steps: int, *, wind=None, mods=None,
                num_threads=1) -> AdvanceResult:
        """``n_steps`` classical RK4 steps of size ``h`` [s] from times ``t0`` (N,) and states
        ``x`` (N, 4) with inputs ``u`` (N, 2) held (broadcastable; None: :attr:`u_nominal`).

        ``wind`` (N, 2) held or (N, n_steps, 2) per step (the caller's value at each step's
        midpoint, held over its four stages), or None. On the grid (``h`` the grid step, ``t0``
        grid or half-grid times) the tables are used by index; otherwise they are built for the
        off-grid stage times. A member that turns non-finite is frozen at its last finite state
        and reported in ``ok``; nothing raises mid-batch. ``num_threads`` (an int >= 1 or
        ``"auto"``): threads the members are split over, bit-identically for any count.
        """
        x = check_state(x, 4, self.state_names)
        if x.ndim != 2:
            raise ValueError(f"x must have shape (N, 4), got {x.shape}")
        N = len(x)
        h = float(h)
        if not (math.isfinite(h) and h > 0.0):
            raise ValueError(f"h must be finite and > 0, got {h!r}")
        n_steps = _positive_int("n_steps", n_steps, minimum=0)
        t0 = self._times(t0, (N,), N, "t0")
        if not np.all(np.isfinite(t0)):
            raise ValueError("t0 must be finite")
        threads = resolve_threads(num_threads)
        slots = self._grid_slots(t0, h, n_steps)
        if slots is not None:
            return self._advance(slots, x, u, h, n_steps, wind, mods, threads)
        return self._advance_off_grid(t0, x, u, h, n_steps, wind, mods, threads)

    def advance_raw(self, t0, x, u, h: float, n_steps: int, wind, mass_scale, inertia_scale, num_threads=1):
        """:meth:`advance` without argument checks, for the environments' hot loop: ``t0`` (N,),
        ``x`` (N, 4), ``u`` (N, 2), ``mass_scale``, ``inertia_scale`` (N,), ``wind``
        (N, n_steps, 2) or None, all float64; returns ``(x, ok)`` (new arrays). Off the grid it
        falls back to the checked :meth:`advance`."""
        slots = self._grid_slots(t0, h, n_steps)
        if slots is None:
            r = self.advance(t0, x, u, h, n_steps, wind=wind,
                             mods=Mods(mass_scale, inertia_scale), num_threads=num_threads)
            return r.x, r.ok
        X = np.array(x, dtype=np.float64, order="C")
        ok = np.empty(len(X), dtype=np.bool_)
        self._kernel(slots, X, _k.as_arg(u[:, 0]), _k.as_arg(u[:, 1]), _k.as_arg(mass_scale),
                     _k.as_arg(inertia_scale), None if wind is None else _k.as_arg(wind), float(h),
                     int(n_steps), ok, num_threads)
        return X, ok

    def _kernel(self, slots, X, A, rz, ms, Is, W, h, n_steps, ok, num_threads):
        """The compiled RK4 on member blocks (in place on X and ok); ``W`` None: no wind."""
        tab, par = self._tables.arrays, self._par
        has_wind = W is not None
        if n_blocks(len(X), num_threads) == 1:
            _k.advance_batch(tab, par, slots, X, A, rz, ms, Is, W if has_wind else _NO_WIND3, has_wind, h, n_steps, ok)
            return

        def block(lo, hi):
            _k.advance_batch(tab, par, slots[lo:hi], X[lo:hi], A[lo:hi], rz[lo:hi], ms[lo:hi], Is[lo:hi],
                             W[lo:hi] if has_wind else _NO_WIND3, has_wind, h, n_steps, ok[lo:hi])

        for_blocks(len(X), num_threads, block)

    def _grid_slots(self, t0, h, n_steps):
        """Table slots (N, 2 n_steps + 1) of the RK4 stages from ``t0`` (N,) with step ``h`` if
        ``h`` is the grid step and every ``t0`` a (half-)grid time, else None."""
        g = self._grid
        if g is None or abs(h - g[1]) > 1e-12 * g[1]:
            return None
        half = self._half_index(np.asarray(t0, dtype=float))
        if half is None:
            return None
        return np.mod(half[:, None] + np.arange(2 * n_steps + 1), 2 * g[2])

    def advance_grid(self, k0, x, u, n_steps: int, *, wind=None, mods=None, num_threads=1) -> AdvanceResult:
        """As :meth:`advance`, from grid indices ``k0`` (N,) (times t0 + k0 h, taken mod
        n_grid) with the grid step h."""
        if self._grid is None:
            raise ValueError("advance_grid needs a grid: construct with n_grid or call set_grid")
        x = check_state(x, 4, self.state_names)
        if x.ndim != 2:
            raise ValueError(f"x must have shape (N, 4), got {x.shape}")
        n_steps = _positive_int("n_steps", n_steps, minimum=0)
        k = np.asarray(k0)
        if not np.issubdtype(k.dtype, np.integer):
            raise ValueError(f"k0 must be integer grid indices, got dtype {k.dtype}")
        try:
            k = np.broadcast_to(k, (len(x),)).astype(np.int64)
        except ValueError:
            raise ValueError(f"k0 must broadcast to ({len(x)},), got shape {k.shape}") from None
        if not self._grid_built:
            self._build_grid()
        n = self._grid[2]
        slots = np.mod(2 * k[:, None] + np.arange(2 * n_steps + 1), 2 * n)
        return self._advance(slots, x, u, self._grid[1], n_steps, wind, mods, resolve_threads(num_threads))

    def _advance(self, slots, x, u, h, n_steps, wind, mods, num_threads=1):
        N = len(x)
        A, rz = self._inputs(x, u, (N,), N)
        ms, Is = self._mods(mods, (N,), N)
        W = None
        if wind is not None:
            W = _k.as_arg(rk4_advance_wind(wind, N, n_steps))
            if not np.all(np.isfinite(W)):
                raise ValueError("wind must be finite")
        X = np.array(x, dtype=float, order="C")
        ok = np.empty(N, dtype=bool)
        self._kernel(_k.as_arg(slots, np.int64), X, _k.as_arg(A), _k.as_arg(rz), _k.as_arg(ms), _k.as_arg(Is),
                     W, h, n_steps, ok, num_threads)
        return AdvanceResult(x=X, ok=ok)

    def _advance_off_grid(self, t0, x, u, h, n_steps, wind, mods, num_threads=1):
        """Stage times t0 + i h/2 through the float-time cache, in member chunks that fit it."""
        N = len(x)
        per = 2 * n_steps + 1
        if per > self._cache_size:
            raise ValueError(f"{per} stage times per member exceed the table cache "
                             f"(cache_size={self._cache_size}); raise cache_size")
        times = t0[:, None] + (0.5 * h) * np.arange(per)
        # members sharing a start time share all stage times: chunk by distinct starts
        ut, inv = np.unique(t0, return_inverse=True)
        inv = inv.reshape(-1)
        per_chunk = max(1, self._cache_size // per)
        if len(ut) <= per_chunk:
            return self._advance(self._tables.slots(times), x, u, h, n_steps, wind, mods, num_threads)
        A, rz = self._inputs(x, u, (N,), N)
        ms, Is = self._mods(mods, (N,), N)
        W = None if wind is None else rk4_advance_wind(wind, N, n_steps)
        X = np.empty((N, 4))
        ok = np.empty(N, dtype=bool)
        for c in range(0, len(ut), per_chunk):
            sel = np.flatnonzero((inv >= c) & (inv < c + per_chunk))
            r = self._advance(self._tables.slots(times[sel]), x[sel], np.stack((A, rz), -1)[sel],
                              h, n_steps, None if W is None else W[sel],
                              Mods(ms[sel], Is[sel]), num_threads)
            X[sel], ok[sel] = r.x, r.ok
        return AdvanceResult(x=X, ok=ok)

    # ------------------------------------------------------------------ diagnostics
    def right_wing(self, t: float, A_sx: float | None = None) -> dict:
        """Rotated right-wing quantities at one (t, A_sx [rad]) (wing frame W, shoulder origin),
        from the shape tables: ``line`` (n, 3) = the lifting line Lambda, and ``chat``,
        ``normal``, ``ell``, ``v_kin`` (n/2, 3) at the element centres Lambda_0, Lambda_2, ..."""
        A = self._u0[0] if A_sx is None else float(A_sx)
        if not A_SX_RANGE[0] < A < A_SX_RANGE[1]:
            raise ValueError(f"A_sx must be in (0, pi/2) rad, got {A!r}")
        s = int(self._slots(np.array([float(t)]))[0])
        tab = self._tables.arrays
        n, hh = self._tables.n, self._tables.h
        V = np.empty((3, tab[0].shape[2]))
        Co = np.empty((3, hh))
        _k.right_wing_batch(tab, self._par, s, A, V, Co)
        V = V.T
        return {"line": V[:n], "chat": V[n:n + hh], "normal": V[n + hh:n + 2 * hh],
                "ell": V[n + 2 * hh:], "v_kin": (V[:n:2] - Co.T) * tab[4][s]}


def _rebuild(params, n_grid, t0, cache_size):
    return BirdFlier(params, n_grid=n_grid, t0=t0, cache_size=cache_size)
