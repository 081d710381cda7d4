"""The one flier protocol that environments, studies and controllers use.

A *flier* is a time-periodic, control-affine-or-not vector field with named states and inputs,
implemented by :class:`flapenv.models.hawkmoth.HawkmothFlier` and
:class:`flapenv.models.bird.BirdFlier`. Everything is batched over a leading member axis and the
hot paths (the field, its Jacobian, the fixed-step RK4 loop of the environments) run in compiled
(numba) kernels; there is no second copy of the physics.

Conventions shared by every flier
---------------------------------
* ``t``: time [s], a float or an array broadcastable to ``x.shape[:-1]``.
* ``x``: states ``(..., n)`` in the order of ``state_names``; angles in radians.
* ``u``: inputs ``(..., n_u)`` in the order of ``input_names`` (physical units, radians for
  angles), broadcastable to the batch.
* ``wind``: inertial air velocity ``(..., 2)`` = (forward-horizontal, down) [m/s], uniform
  around the flier, or None. A flier that cannot feel a component (the hawkmoth restrains
  forward motion) documents which one it uses.
* ``mods``: per-member parameter modifications, a :class:`Mods` or None. ``mass_scale`` and
  ``inertia_scale`` are **multiplicative** scales of the body mass and pitch inertia (1 = nominal).
* Non-finite states never raise: ``f`` returns non-finite derivatives for those members, and
  ``advance`` freezes a member at its last finite state and reports it in ``ok``.

Beyond :class:`Flier`: :class:`AveragingFlier` is the split ``ẋ = Z(x) + Y(x) τ(t)`` of a flier
driven by one periodic input, what vibrational averaging needs (the hawkmoth); :class:`FlierField`
is the one adapter from a flier to the generic ``f(t, x, p)`` / ``dfdx(t, x, p)`` contract of
:mod:`analysis` (shooting, continuation, averaging, linearisation).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from flapenv.checks import integer

__all__ = ["Flier", "AveragingFlier", "FlierField", "Mods", "AdvanceResult", "as_mods", "batch_inputs"]


@dataclass(frozen=True)
class Mods:
    """Per-member body modifications (arrays broadcastable to the batch, or floats).

    Attributes
    ----------
    mass_scale : float or ndarray
        Body mass factor [-] (> 0): m_body → m_body · mass_scale (wing mass unchanged).
    inertia_scale : float or ndarray
        Body pitch-inertia factor [-] (> 0): I_body → I_body · inertia_scale.
    """

    mass_scale: object = 1.0
    inertia_scale: object = 1.0


def as_mods(mods, n: int):
    """(mass_scale (n,), inertia_scale (n,)) float arrays from a :class:`Mods`, a dict with the
    same keys, or None; validated (finite, > 0)."""
    if mods is None:
        return np.ones(n), np.ones(n)
    if isinstance(mods, dict):
        unknown = set(mods) - {"mass_scale", "inertia_scale"}
        if unknown:
            raise ValueError(f"mods: unknown keys {sorted(unknown)}; allowed: mass_scale, inertia_scale")
        mods = Mods(**mods)
    if not isinstance(mods, Mods):
        raise TypeError(f"mods must be a Mods, a dict or None, got {type(mods).__name__}")
    out = []
    for name in ("mass_scale", "inertia_scale"):
        v = np.asarray(getattr(mods, name), dtype=float)
        try:
            v = np.broadcast_to(v, (n,))
        except ValueError:
            raise ValueError(f"mods.{name} must broadcast to ({n},), got shape {v.shape}") from None
        if not np.all(np.isfinite(v) & (v > 0)):
            raise ValueError(f"mods.{name} must be finite and > 0 (a multiplicative scale)")
        out.append(np.ascontiguousarray(v, dtype=float))
    return out[0], out[1]


def batch_inputs(name, value, n: int, width: int):
    """A float array (n, width) broadcast from ``value`` (finite-checked is the caller's job)."""
    a = np.asarray(value, dtype=float)
    try:
        return np.ascontiguousarray(np.broadcast_to(a, (n, width)))
    except ValueError:
        raise ValueError(f"{name} must broadcast to ({n}, {width}), got shape {a.shape}") from None


@dataclass(frozen=True)
class AdvanceResult:
    """What :meth:`Flier.advance` returns.

    Attributes
    ----------
    x : ndarray (N, n)
        States after the steps (a member that turned non-finite is frozen at its last finite
        state).
    ok : ndarray of bool (N,)
        False where the integration turned non-finite.
    """

    x: np.ndarray
    ok: np.ndarray


@runtime_checkable
class Flier(Protocol):
    """What every flier model provides (see the module docstring for the conventions)."""

    name: str
    state_names: tuple
    input_names: tuple
    params: object

    @property
    def period(self) -> float:
        """Flapping period T [s]."""

    @property
    def u_nominal(self) -> np.ndarray:
        """Inputs ``(n_u,)`` of the parameter set's own gait (the trim inputs of the paper)."""

    def f(self, t, x, u=None, *, wind=None, mods=None) -> np.ndarray:
        """dx/dt, shape ``(..., n)``; ``u=None`` → :attr:`u_nominal`."""

    def f_and_dfdx(self, t, x, u=None, *, wind=None, mods=None):
        """(dx/dt (..., n), ∂f/∂x (..., n, n)) from one kernel evaluation."""

    def advance(self, t0, x, u, h: float, n_steps: int, *, wind=None, mods=None,
                num_threads=1) -> AdvanceResult:
        """``n_steps`` classical RK4 steps of size ``h`` from times ``t0`` (N,) and states
        ``x`` (N, n) with inputs ``u`` (N, n_u) held; ``wind`` (N, 2) held or (N, n_steps, 2)
        per step (evaluated at each step's midpoint), or None. The members are split over
        ``num_threads`` threads (an int >= 1 or ``"auto"``), bit-identically for any count."""

    def advance_raw(self, t0, x, u, h: float, n_steps: int, wind, mass_scale, inertia_scale, num_threads=1):
        """:meth:`advance` without argument checks (the environments' hot loop): every array
        float64 and C-contiguous, ``t0`` (N,), ``x`` (N, n), ``u`` (N, n_u), ``wind``
        (N, n_steps, 2) or None, ``mass_scale``/``inertia_scale`` (N,), ``num_threads`` a
        positive int; returns ``(x, ok)``."""


@runtime_checkable
class AveragingFlier(Flier, Protocol):
    """A flier driven by one periodic input, ``ẋ = Z(x) + Y(x) τ(t)``, with the two fields apart.

    Vibrational (VOC) averaging treats the input field Y as the *flapping flow* (its flow
    ``φ^Y_s`` moves the state along the stroke) and pulls the drift Z back along it; the
    averaged field is the cycle mean of ``(Dφ^Y_s)⁻¹ Z(φ^Y_s(x))`` at ``s = ∫ τ``. Everything is
    batched over ``x[..., n]``. ``sigma``: a frozen stroke sign (array broadcastable to the
    batch, e.g. ±1) in place of the flier's own sign function of the state, or None.
    """

    def drift(self, x, *, sigma=None) -> np.ndarray:
        """The drift (input-free) field Z(x), shape ``(..., n)``."""

    def input_field(self, x, *, sigma=None) -> np.ndarray:
        """The input field Y(x) (the field one unit of τ adds), shape ``(..., n)``."""

    def drift_and_input_field(self, x, *, sigma=None):
        """(Z(x), Y(x)) from one kernel evaluation."""

    def drift_jacobian(self, x, *, sigma=None) -> np.ndarray:
        """∂Z/∂x, shape ``(..., n, n)``."""

    def input_field_jacobian(self, x, *, sigma=None) -> np.ndarray:
        """∂Y/∂x, shape ``(..., n, n)``."""

    def torque(self, t, u=None):
        """The input τ(t) for inputs ``u`` (None: :attr:`u_nominal`), broadcast over ``t``."""


class FlierField:
    """A flier as the generic vector field ``f(t, x, p)`` / ``dfdx(t, x, p)`` of :mod:`analysis`.

    The one adapter between the :class:`Flier` protocol and the numerics that know nothing of
    fliers. What the third argument ``p`` means:

    * ``None``: :attr:`flier` with the inputs ``u`` given here (None: its ``u_nominal``);
    * a :class:`Flier`: that flier with its own ``u_nominal`` (e.g. a continuation whose
      parameter builds a flier per value, ``make_p=lambda s: Flier(params(s))``);
    * anything else: the inputs of :attr:`flier`, an array ``(..., n_u)`` or a sequence of
      ``n_u`` components each broadcastable to the batch (e.g. ``(U1_per_member, U2)`` when a
      shooting solves for one input).

    ``dfdx`` comes from the flier's ``f_and_dfdx``; the ``f`` value of that same call is kept
    and handed to the next ``f`` request with the *same* ``t``, ``x`` and ``p`` objects (a
    variational integrator asks for both at every stage), so each stage costs one kernel call.

    Parameters
    ----------
    flier : Flier or None
        The flier for ``p`` = None or inputs (None: ``p`` must always be a flier).
    u : array_like or None
        Inputs for ``p`` = None.
    wind, mods
        Passed to every call (see :class:`Flier`).
    """

    def __init__(self, flier=None, u=None, *, wind=None, mods=None):
        self.flier, self.u, self.wind, self.mods = flier, u, wind, mods
        self._key = None
        self._f = None
        self._last = None

    def _resolve(self, p):
        if p is None:
            return self.flier, self.u
        if p is self._last:
            return p, None
        if not isinstance(p, (tuple, list, np.ndarray)) and isinstance(p, Flier):
            self._last = p  # a continuation asks for the same flier many times in a row
            return p, None
        if self.flier is None:
            raise TypeError(f"p must be a Flier (this field has no flier of its own), got {type(p).__name__}")
        if isinstance(p, (tuple, list)):
            p = np.stack(np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in p)), axis=-1)
        return self.flier, p

    def f(self, t, x, p=None) -> np.ndarray:
        """dx/dt of the flier (see the class docstring for ``p``)."""
        key = self._key
        if key is not None and key[0] is t and key[1] is x and key[2] is p:
            self._key = None
            return self._f
        flier, u = self._resolve(p)
        return flier.f(t, x, u, wind=self.wind, mods=self.mods)

    __call__ = f

    def dfdx(self, t, x, p=None) -> np.ndarray:
        """∂f/∂x of the flier, shape ``(..., n, n)`` (its ``f`` value kept for the next call)."""
        flier, u = self._resolve(p)
        fx, J = flier.f_and_dfdx(t, x, u, wind=self.wind, mods=self.mods)
        self._key, self._f = (t, x, p), fx
        return J

    def f_and_dfdx(self, t, x, p=None):
        """(dx/dt, ∂f/∂x) from one evaluation."""
        flier, u = self._resolve(p)
        return flier.f_and_dfdx(t, x, u, wind=self.wind, mods=self.mods)


def count(name: str, v, minimum: int = 0) -> int:
    """``v`` as an int >= ``minimum`` (:func:`flapenv.checks.integer`); a bool or a float is a
    ValueError here, as the fliers have always reported a bad step or grid count."""
    try:
        return integer(name, v, lo=minimum)
    except TypeError as e:
        raise ValueError(str(e)) from None


def check_state(x, n: int, names) -> np.ndarray:
    """x as a float array (..., n) or a ValueError naming the layout."""
    x = np.asarray(x, dtype=float)
    if x.ndim == 0 or x.shape[-1] != n:
        raise ValueError(f"x must have shape (..., {n}) = {list(names)}, got {np.shape(x)}")
    return x


def rk4_advance_wind(wind, N: int, n_steps: int):
    """Wind as a contiguous (N, n_steps, 2) array (zeros for None)."""
    if wind is None:
        return np.zeros((N, n_steps, 2))
    w = np.asarray(wind, dtype=float)
    if w.ndim == 2:
        w = w[:, None, :]
    try:
        w = np.broadcast_to(w, (N, n_steps, 2))
    except ValueError:
        raise ValueError(f"wind must have shape ({N}, 2) or ({N}, {n_steps}, 2), got {np.shape(wind)}") from None
    return np.ascontiguousarray(w)
