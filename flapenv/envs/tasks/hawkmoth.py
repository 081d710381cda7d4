"""The hawkmoth's runtime tasks: hover (``flapenv/HawkmothHover-v0``), a change of hover altitude
(``flapenv/HawkmothAltitude-v0``: the hover cycle shifted in z) and hover under a gust schedule
(``flapenv/HawkmothGusts-v0``); their declarations are in :mod:`flapenv.registry`."""

from __future__ import annotations

import dataclasses
from typing import Optional

import numpy as np

from ... import registry
from ...models import hawkmoth as hm
from ...cycles import TrimCycle
from ..disturbances import GustSchedule
from . import FlierTask, _short, resolve_trim

__all__ = ["HawkmothTask", "HoverFlier", "HawkmothAltitudeTask", "HawkmothGustsTask", "shifted_cycle", "GUSTS_DEFAULT",
           "CLIMB_DEFAULT_M", "CLIMB_MAX_M"]

_SPEC = registry.FLIERS["hawkmoth"]
_ALTITUDE = registry.TASKS["hawkmoth_altitude"]
_CLIMB = {a.name: a for a in _ALTITUDE.arguments}["climb_m"]
_ACTION_FRACTION = {a.name: a for a in _SPEC.arguments}["action_fraction"]
_FREQUENCY = {a.name: a for a in _SPEC.arguments}["frequency_factor"]

#: Default and largest altitude change of ``flapenv/HawkmothAltitude-v0`` [m] (declared in
#: :data:`flapenv.registry.TASKS`, where the reasons are written).
CLIMB_DEFAULT_M = _CLIMB.default
CLIMB_MAX_M = _CLIMB.hi
#: The gust schedule of ``flapenv/HawkmothGusts-v0`` (its declaration's).
GUSTS_DEFAULT = GustSchedule(**registry.TASKS["hawkmoth_gusts"].gust_schedule)


class HoverFlier(hm.HawkmothFlier):
    """The hawkmoth flier of an env: its :attr:`u_nominal` is the torque of the cycle the env
    flies (``trim.inputs`` ``(U1*, U2*)``), not the paper's reference torque ``(U†, 0)``
    (still ``params.U_dagger``), so that what the flier reports is what it flies at zero action."""

    def __init__(self, params: Optional[hm.HawkmothParams], u_trim):
        super().__init__(params)
        self._u_trim = np.array(u_trim, dtype=float)

    @property
    def u_nominal(self) -> np.ndarray:
        """(U1*, U2*) [N m]: the torque harmonics of the hover cycle flown."""
        return self._u_trim.copy()


class HawkmothTask(FlierTask):
    """Hover of the three-DOF hawkmoth (``flapenv.models.hawkmoth``) with torque-harmonic control.

    Inputs: the flap torque ``τ = U1 cos ωt + U2 sin ωt``; actions modulate ``U1`` and ``U2``
    about the trim values by ``±action_fraction · U†`` (the declaration
    :data:`flapenv.registry.FLIERS` ``["hawkmoth"]`` says why 5 %). The hover solve sets the
    torques, no parameter: ``params`` is flown as given.
    """

    spec = _SPEC
    name = "HawkmothHover"

    def __init__(self, params: Optional[hm.HawkmothParams] = None, trim: Optional[TrimCycle] = None,
                 action_fraction: float = _ACTION_FRACTION.default,
                 frequency_factor: float = _FREQUENCY.default):
        if params is not None and not isinstance(params, hm.HawkmothParams):
            raise TypeError(f"params must be a HawkmothParams or None, got {type(params).__name__}")
        af = _ACTION_FRACTION.check(action_fraction)
        ff = _FREQUENCY.check(frequency_factor)
        self.frequency_factor = ff
        if ff != 1.0:  # the study module (scipy's solvers) is loaded only for another frequency
            from ...studies.hawkmoth import high_frequency_params

            params = high_frequency_params(params, ff)
        self.flier = hm.HawkmothFlier(params)
        self.trim = resolve_trim("hawkmoth", self.flier.params, trim)
        Ud = self.flier.params.U_dagger
        self.u_trim = np.array([self.trim.inputs["U1"], self.trim.inputs["U2"]], dtype=float)
        self.flier = HoverFlier(self.flier.params, self.u_trim)
        self.action_scale = np.array([af * Ud, af * Ud])

    legend = (("body", "body"), ("wing", "wing: span, chord at 72 % span"))

    def action_labels(self):
        s = self.action_scale
        return (f"U1 (cos) ±{_short(s[0])} N·m", f"U2 (sin) ±{_short(s[1])} N·m")

    def view_centre(self, t, x_ref):
        return np.array([0.0, -x_ref[0]])

    def side_view(self, t, x, u):
        p = self.flier.params
        z, phi, th = x[0], x[1], x[2]
        c, s = np.cos(th), np.sin(th)

        def to_view(xb, zb):  # body (x fwd, z down) -> view (x fwd, z up), body at (0, -z)
            return np.stack([c * xb + s * zb, -(-s * xb + c * zb) - z], -1)

        L = 0.045  # body length [m] (Manduca sexta, for the drawing only)
        ang = np.linspace(0, 2 * np.pi, 25)
        body = to_view(0.5 * L * np.cos(ang) - 0.005, 0.006 * np.sin(ang))
        # wing: span projected on the stroke plane (body x-y plane), chord at the centre of pressure
        sigma = 1.0 if x[4] >= 0 else -1.0
        eta = p.alpha_m if sigma > 0 else np.pi - p.alpha_m
        r_cp = p.R * 0.72
        tip = to_view(np.array([0.0, p.R * np.sin(phi)]), np.zeros(2))
        cx = r_cp * np.sin(phi)
        chord = to_view(cx + 0.5 * p.c_bar * np.cos(eta) * np.array([1, -1]), -0.5 * p.c_bar * np.sin(eta) * np.array([1, -1]))
        return [(body, "body"), (tip, "wing"), (chord, "wing")]


def shifted_cycle(trim: TrimCycle, dz: float) -> TrimCycle:
    """The hover cycle moved by ``dz`` [m] in z (positive down). The hawkmoth's equations never
    read z (it enters only through ż = w and the linear potential −m g z, whose gradient is
    constant; the compiled kernels' atoms are sin/cos φ, θ and the velocities), so the shifted
    states are a periodic orbit with the same state-transition matrices and multipliers
    (tested by integrating the full model, ``tests/envs/test_tasks.py``)."""
    x = np.array(trim.x, dtype=float)
    x[:, 0] += float(dz)
    meta = dict(trim.meta, z_shift_m=float(dz), source_of_shift="flapenv.envs.tasks.hawkmoth.shifted_cycle")
    return dataclasses.replace(trim, x=x, meta=meta)


class HawkmothAltitudeTask(HawkmothTask):
    """Change of hover altitude: the reference is the hover cycle raised by ``climb_m`` (z is
    positive down: ``z_target = z* − climb_m``), episodes start on the hover cycle itself."""

    name = "HawkmothAltitude"

    def __init__(self, params: Optional[hm.HawkmothParams] = None, trim: Optional[TrimCycle] = None,
                 action_fraction: float = _ACTION_FRACTION.default, climb_m: float = CLIMB_DEFAULT_M,
                 frequency_factor: float = _FREQUENCY.default):
        c = _CLIMB.check(climb_m)
        super().__init__(params, trim, action_fraction, frequency_factor)
        self.climb_m = c
        self.start_trim = self.trim
        self.trim = shifted_cycle(self.trim, -c)


class HawkmothGustsTask(HawkmothTask):
    """Hover under a schedule of gusts (the hover task; the gusts are the env's configuration)."""

    name = "HawkmothGusts"
