"""The bird's runtime tasks: level flight (``flapenv/BirdFlight-v0``), the transition from level
flight to a climbing or descending cycle of the amplitude family (``flapenv/BirdClimb-v0``,
``flapenv/BirdDescend-v0``) and level flight under a gust schedule (``flapenv/BirdGusts-v0``);
their declarations are in :mod:`flapenv.registry`."""

from __future__ import annotations

import dataclasses
import math
import warnings
from typing import Optional

import numpy as np

from ... import registry
from ...models.bird import BirdFlier, BirdParams, get_model
from ...cycles import TrimCycle
from ..disturbances import GustSchedule
from . import FlierTask, resolve_trim

__all__ = ["BirdTask", "BirdClimbTask", "BirdGustsTask", "CLIMB_TARGETS", "GUSTS_DEFAULT", "with_flown_amplitude"]

_SPEC = registry.FLIERS["bird"]
_ARGS = {a.name: a for a in _SPEC.arguments}
_TARGET = {a.name: a for a in registry.TASKS["bird_climb"].arguments}["target"]

#: ``target`` of ``flapenv/BirdClimb-v0`` -> the shipped cycle it regulates to
#: (:data:`flapenv.trimming.AMPLITUDE_CYCLES`: A_sx = 45.5° climbs at +0.12 m/s, 41.0°
#: descends at −0.11 m/s; why these amplitudes is written there).
CLIMB_TARGETS = dict(registry.CLIMB_TARGETS)
#: The gust schedule of ``flapenv/BirdGusts-v0`` (its declaration's).
GUSTS_DEFAULT = GustSchedule(**registry.TASKS["bird_gusts"].gust_schedule)


def with_flown_amplitude(params: Optional[BirdParams], trim: TrimCycle, explicit: bool, cycle: str = "bird") -> BirdParams:
    """``params`` with the shoulder flapping amplitude the cycle flies (``trim.inputs["A_sx"]``:
    the trim solve sets it). With ``explicit`` (the user passed ``params``) a differing amplitude
    is announced with a ``UserWarning`` naming the value given and the value flown."""
    params = BirdParams() if params is None else params
    flown = float(trim.inputs["A_sx"])
    given = float(params.gait.shoulder_z.amplitude)
    if given == flown:
        return params
    if explicit:
        warnings.warn(f"params.gait.shoulder_z.amplitude (A_sx) = {math.degrees(given):.6g} deg is replaced by the "
                      f"trim solve: the {cycle} cycle flies A_sx = {math.degrees(flown):.6g} deg (the flier's "
                      f"params and u_nominal report it)", UserWarning, stacklevel=2)
    law = dataclasses.replace(params.gait.shoulder_z, amplitude=flown)
    return dataclasses.replace(params, gait=dataclasses.replace(params.gait, shoulder_z=law))


class BirdTask(FlierTask):
    """Level flight of the northern bald ibis model (``flapenv.models.bird``).

    Inputs: the shoulder flapping amplitude ``A_sx`` [rad in the model, degrees in the docs] and
    the shoulder's fore–aft position relative to the centre of mass ``r_sh_z`` [m] (negative =
    ahead of the CG); actions move them by ``±amplitude_range_deg`` and ``±root_range_m``
    (:data:`flapenv.registry.FLIERS` ``["bird"]`` says why). The level-flight solve sets the
    amplitude: the flier is built with the amplitude it flies (:func:`with_flown_amplitude`).
    """

    spec = _SPEC
    name = "BirdFlight"
    cycle = "bird"  # the reference cycle's name (flapenv.cycles.SHIPPED)

    def __init__(self, params: Optional[BirdParams] = None, trim: Optional[TrimCycle] = None,
                 amplitude_range_deg: float = _ARGS["amplitude_range_deg"].default,
                 root_range_m: float = _ARGS["root_range_m"].default):
        if params is not None and not isinstance(params, BirdParams):
            raise TypeError(f"params must be a BirdParams or None, got {type(params).__name__}")
        amplitude_range_deg = _ARGS["amplitude_range_deg"].check(amplitude_range_deg)
        root_range_m = _ARGS["root_range_m"].check(root_range_m)
        given = BirdParams() if params is None else params
        self.trim = resolve_trim(self.cycle, given, trim)
        self.flier = BirdFlier(with_flown_amplitude(given, self.trim, params is not None, self.cycle))
        self.flier.set_grid(self.trim.t[0], self.trim.n_nodes)  # shape tables keyed by grid index
        self.u_trim = np.array([self.trim.inputs["A_sx"], self.trim.inputs["r_sh_z"]], dtype=float)
        self.action_scale = np.array([np.radians(float(amplitude_range_deg)), float(root_range_m)])
        self._geo_models = {}

    def __getstate__(self):
        d = dict(self.__dict__)
        d["_geo_models"] = {}
        return d

    legend = (("body", "body"), ("body_open", "head and bill"), ("wing", "wing leading edge"),
              ("feather", "feather tips (trailing edge)"))

    def action_labels(self):
        s = self.action_scale
        return (f"A_sx (amplitude) ±{np.degrees(s[0]):.3g}°", f"r_sh_z (shoulder) ±{100 * s[1]:.3g} cm")

    def view_centre(self, t, x_ref):
        return np.zeros(2)

    def _geometry(self, t, u):
        A = round(float(np.degrees(u[0])), 3)
        mdl = self._geo_models.get(A)
        if mdl is None:
            mdl = self._geo_models[A] = get_model(self.flier.params.with_amplitude(A))
        return mdl.geometry(float(t))

    def top_view(self, t, x, u):
        """The wing planforms seen from above (forward up): the span folds and the feathers
        sweep through the wingbeat, the morphing a side view hides."""
        geo = self._geometry(t, u)
        rz = float(u[1])
        le, te = geo.leading_edge, geo.trailing_edge  # wing frame: x span, y up, z back

        def plan(p, side):  # (lateral, forward) of points of one wing, shoulder at -rz ahead
            return np.stack([side * (0.06 + p[:, 0]), -(p[:, 2] + rz)], -1)

        ang = np.linspace(0, 2 * np.pi, 25)
        body = np.stack([0.06 * np.sin(ang), 0.22 * np.cos(ang) + 0.02], -1)
        lines = [(body, "body")]
        for side in (1.0, -1.0):
            lines += [(plan(le, side), "wing"), (plan(te, side), "feather")]
        return {"lines": lines, "metres_across": 1.3, "title": "top view, forward up (planform)"}

    def side_view(self, t, x, u):
        geo = self._geometry(t, u)
        th = x[3]
        c, s = np.cos(th), np.sin(th)
        rz = float(u[1])

        def to_view(p):  # wing frame W (x span, y up, z back), shoulder origin -> (x fwd, z up)
            fwd, up = -(p[:, 2] + rz), p[:, 1]
            return np.stack([c * fwd - s * up, s * fwd + c * up], -1)

        ang = np.linspace(0, 2 * np.pi, 25)
        body = np.stack([0.22 * np.cos(ang) + 0.02, 0.05 * np.sin(ang)], -1)
        body = np.stack([c * body[:, 0] - s * body[:, 1], s * body[:, 0] + c * body[:, 1]], -1)
        head = np.array([[0.24, 0.0], [0.34, 0.02], [0.46, -0.06]])  # neck and the ibis' long bill
        head = np.stack([c * head[:, 0] - s * head[:, 1], s * head[:, 0] + c * head[:, 1]], -1)
        return [(body, "body"), (head, "body_open"), (to_view(geo.leading_edge), "wing"), (to_view(geo.trailing_edge), "feather")]


class BirdClimbTask(BirdTask):
    """Transition from level flight to a climbing or descending cycle of the amplitude family.

    The reference is the target cycle (``target``: :data:`CLIMB_TARGETS`) and the action is
    centred on *its* inputs (zero action = the target amplitude); episodes start on the level
    cycle, whose amplitude must lie inside the action range — checked: the offset
    (+2.18° / −2.32°) must not exceed ``amplitude_range_deg`` (±3° by default: 73 % / 77 % of it).
    """

    name = "BirdClimb"

    def __init__(self, params: Optional[BirdParams] = None, trim: Optional[TrimCycle] = None,
                 amplitude_range_deg: float = _ARGS["amplitude_range_deg"].default,
                 root_range_m: float = _ARGS["root_range_m"].default, target: str = _TARGET.default):
        target = _TARGET.check(target)
        self.cycle = CLIMB_TARGETS[target]
        self.target = target
        # trim: the level cycle to start on (as for BirdFlight); the target is shipped or solved
        super().__init__(params, None, amplitude_range_deg, root_range_m)
        self.start_trim = resolve_trim("bird", self.flier.params, trim)
        offset = float(np.degrees(self.start_trim.inputs["A_sx"] - self.trim.inputs["A_sx"]))
        if abs(offset) > float(amplitude_range_deg):
            raise ValueError(f"amplitude_range_deg must cover the level cycle's amplitude offset from the {target} "
                             f"cycle ({offset:+.2f} deg), got {amplitude_range_deg}")
        self.amplitude_offset_deg = offset


class BirdGustsTask(BirdTask):
    """Level flight under a schedule of gusts (the gusts are the env's configuration)."""

    name = "BirdGusts"
