"""Success against each randomised animal's own trim cycle (``info["is_success_own_cycle"]``).

A randomised animal (mass, inertia) cannot stay on the nominal cycle: it settles on a cycle of
its own (the bird's root offset is an input offset its root action cancels: not an axis). :class:`OwnCycleTracker` keeps, per member, that cycle on the
env grid, interpolated from :func:`flapenv.own_cycles.grid_for` at the episode's drawn
parameters (the grid is loaded at the first randomised reset), and the success distance to it.
A member that is not randomised is measured against the reference cycle itself, so the two
successes agree exactly at nominal parameters; a member drawn outside the grid has no own cycle
(its own-cycle success is False). Observations, rewards and termination never see it.
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from .. import registry
from ..own_cycles import GRIDS, grid_for

__all__ = ["OwnCycleTracker"]


class OwnCycleTracker:
    """Own cycles of ``n`` members of ``task``'s environment; ``None`` from :meth:`for_task` when
    its target has no own-cycle grid (targets other than the regulation cycles)."""

    def __init__(self, task, n: int, x_ref: np.ndarray, x_start: np.ndarray):
        self.task = task
        self.flier = task.spec.name
        self.x_ref = x_ref
        # the altitude task regulates to the hover cycle shifted in z: so is each own cycle
        self.shift = x_ref - x_start
        self.x_own = None  # (n, nodes, n_state), allocated at the first randomised reset
        self.own = np.zeros(int(n), dtype=bool)  # member measured against its own cycle
        self.cost = np.zeros(int(n))
        self._grid = None

    @classmethod
    def for_task(cls, task, n, x_ref, x_start) -> Optional["OwnCycleTracker"]:
        alias = getattr(task, "alias", None)
        if alias is None or registry.task(alias).target_cycle not in GRIDS:
            return None
        return cls(task, n, x_ref, x_start)

    def reset(self, idx, mass_scale, inertia_scale, u_offset):
        """Members ``idx`` begin episodes with these parameters."""
        deltas = []
        names = self.task.randomizable
        grid_axes = GRIDS[self.flier]
        for name, _ in grid_axes:
            tgt = names[name].target
            if tgt == "mass_scale":
                deltas.append(mass_scale[idx] - 1.0)
            elif tgt == "inertia_scale":
                deltas.append(inertia_scale[idx] - 1.0)
            else:
                deltas.append(u_offset[idx, int(tgt.split(":")[1])])
        pts = np.stack(deltas, axis=-1)
        own = np.any(pts != 0.0, axis=-1)
        self.own[idx] = own
        if not own.any():
            return
        if self._grid is None:
            self._grid = grid_for(self.flier, self.task.params)
            self.x_own = np.repeat(self.x_ref[None], self.own.size, axis=0)
        sel = np.asarray(idx)[own]
        self.x_own[sel] = self._grid.cycles(pts[own])[:, :-1] + self.shift[None]

    def update(self, x, k, cost):
        """The success distance² after a step (members' states ``x`` at grid indices ``k``;
        ``cost`` the distance² to the reference cycle, used for the members not randomised)."""
        if self.x_own is None or not self.own.any():
            self.cost[:] = cost
            return self.cost
        spec = self.task
        d = (x - self.x_own[np.arange(x.shape[0]), k]) / spec.state_scale
        c = np.sum(spec.reward_weights * d * d, axis=-1)
        self.cost[:] = np.where(self.own, c, cost)
        return self.cost
