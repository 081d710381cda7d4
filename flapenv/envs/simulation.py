"""The batched simulation core: ``N`` fliers around a trim cycle, stepped in one compiled call.

Used by both the scalar and the native vector environment, so that they agree step for step.
The task *declares* (names, scales, envelope, reward weights, which wind components the model
feels, which parameters may be randomised and how far); the core *does*: it steps the flier
model through the one :class:`flapenv.models.protocol.Flier` interface (the compiled RK4
``advance``), and keeps phase, observation, reward and termination in one compiled call.
"""

from __future__ import annotations

import numpy as np
from scipy.special import ndtri

from .. import checks
from . import _kernels
from .config import RESET_OPTIONS, EnvConfig, ResetOptions, parse_perturbation, parse_size
from .own_cycle import OwnCycleTracker
from .realism import RealismState
from .tasks import FlierTask

__all__ = ["FlierCore", "SUCCESS_RADIUS"]

#: Weighted deviation sqrt(Σ wᵢ (δxᵢ/sᵢ)²) within which an episode that ends counts as a success
#: (the size of the default initial perturbation); see ``info["is_success"]``.
SUCCESS_RADIUS = 0.5


class FlierCore:
    """Batched simulation of ``N`` fliers around a trim cycle.

    Time is discretised on the trim cycle's own RK4 grid (``N_nodes`` steps per wingbeat, the
    grid the cycle was solved on), so a flier started on the cycle with zero action stays on it
    to the shooting residual. A control decision spans ``steps_per_decision`` grid steps.
    """

    def __init__(self, task: FlierTask, cfg: EnvConfig, n: int, num_threads: int = 1):
        self.task, self.cfg, self.n = task, cfg, int(n)
        self.num_threads = int(num_threads)  # the flier's advance splits the members over these
        tr = task.trim
        nodes = tr.n_nodes
        D = cfg.decisions_per_wingbeat
        if nodes % D:
            divs = [d for d in range(1, nodes + 1) if nodes % d == 0]
            raise ValueError(f"decisions_per_wingbeat must divide the trim grid ({nodes} steps); allowed: {divs}")
        self.m = nodes // D
        self.nodes = nodes
        self.h = tr.period / nodes
        self.dt = self.m * self.h
        self.x_ref = np.ascontiguousarray(tr.x[:-1])  # (nodes, n)
        self.t_grid = tr.t[0] + self.h * np.arange(nodes)
        self.u_ref = np.asarray(task.u_trim, float)
        self.a_scale = np.asarray(task.action_scale, float)
        P = tr.floquet_basis()[:-1]
        self.P = P
        self.P_inv = np.linalg.inv(P)
        self.unstable = np.abs(tr.multipliers) > 1.0
        self.stable = ~self.unstable & (np.abs(tr.multipliers) < 1 - 1e-6)
        # where episodes start: the reference cycle, or the task's start cycle (perturbation
        # directions "unstable"/"stable" then from the start cycle's own Floquet basis)
        st = task.start_trim
        if st is None:
            self.x_start, self.P_start = self.x_ref, P
            self.unstable_start, self.stable_start = self.unstable, self.stable
        else:
            if st.n_nodes != nodes or st.period != tr.period or not np.array_equal(st.t, tr.t) \
                    or st.x.shape != tr.x.shape:
                raise ValueError("the start cycle must share the reference cycle's grid (period, nodes, times)")
            self.x_start = np.ascontiguousarray(st.x[:-1])
            self.P_start = st.floquet_basis()[:-1]
            self.unstable_start = np.abs(st.multipliers) > 1.0
            self.stable_start = ~self.unstable_start & (np.abs(st.multipliers) < 1 - 1e-6)
        self.scale = np.asarray(task.state_scale, float)
        self.env_bound = np.asarray(task.envelope, float)
        self.obs_bound = self.env_bound / self.scale
        self.weights = np.asarray(task.reward_weights, float)
        self.effort_w = float(task.effort_weight)
        self.wind_mask = np.zeros(2)
        self.wind_mask[list(task.wind_components)] = 1.0
        n_s, n_a = task.n_state, task.n_action
        self.n_obs = n_s + 2 + n_a
        # state
        N = self.n
        self.k = np.zeros(N, dtype=np.int64)  # grid index within the wingbeat
        self.beat = np.zeros(N, dtype=np.int64)
        self.x = np.tile(self.x_ref[0], (N, 1))
        self.a_prev = np.zeros((N, n_a))
        self.t_episode = np.zeros(N)
        self.gust_start = np.zeros(N)
        gs = cfg.gust_schedule
        self.sched_start = np.zeros((N, gs.count if gs is not None else 0))  # onsets [s] of a gust schedule
        self.sched_amp = np.zeros_like(self.sched_start)  # their signed peak speeds [m/s]
        self.turb = np.zeros((N, 2))
        self.mass_scale = np.ones(N)
        self.inertia_scale = np.ones(N)
        self.u_offset = np.zeros((N, n_a))
        self._rand = list(task.randomizable.items())
        # outputs (reused buffers; the envs hand out copies)
        self._x_out = np.empty((N, n_s))
        self._obs = np.empty((N, self.n_obs), np.float32)
        self._dev = np.empty((N, n_s))
        self._rew = np.empty(N)
        self._term = np.empty(N, dtype=bool)
        self.cost = np.zeros(N)  # Σ wᵢ (δxᵢ/sᵢ)² after the last step
        self.effort = np.zeros(N)  # mean(a²) of the last step
        self.realism = cfg.realism
        self.rs = RealismState(cfg.realism, N, self.n_obs, n_s, n_a, self.dt) if cfg.realism.active else None
        self.state_margin = np.ones((N, n_s))  # 1 − |δxᵢ|/envelopeᵢ after the last step
        self.input_margin = np.ones((N, n_a))  # 1 − |a_cmd,j| of the last step
        self.applied = np.zeros((N, n_a))  # action the actuators applied in the last step
        self._default_options = self.parse_options(None)
        # success against each randomised member's own cycle (info["is_success_own_cycle"])
        self.own_cycle = OwnCycleTracker.for_task(task, N, self.x_ref, self.x_start)
        _kernels.warm_up()

    # -- phase and reference --------------------------------------------------------------------
    def t_abs(self, idx=slice(None)):
        """Model time of each member (the model is T-periodic; the wingbeat count is kept apart
        to keep the argument of the periodic functions small)."""
        return self.t_grid[self.k[idx]]

    def deviation(self, idx=slice(None)):
        return self.x[idx] - self.x_ref[self.k[idx]]

    def floquet_coordinates(self, dev, k):
        return np.einsum("bij,bj->bi", self.P_inv[k], dev)

    # -- reset ----------------------------------------------------------------------------------
    def parse_options(self, options) -> dict:
        """Validated per-reset options (they apply to the episodes begun by that reset only)."""
        if options is None:
            options = {}
        if not isinstance(options, dict):
            raise TypeError(f"options must be a dict or None, got {type(options).__name__}")
        unknown = [k for k in options if k not in RESET_OPTIONS]
        if unknown:
            raise ValueError(f"reset options: unknown key(s) {unknown}; allowed: {RESET_OPTIONS}")
        cfg = self.cfg
        out = ResetOptions({
            "size": parse_size("perturbation", options.get("perturbation", cfg.perturbation)),
            "direction": parse_perturbation(options.get("perturbation_direction", cfg.perturbation_direction),
                                            self.task.n_state),
            "randomize": (self.task.check_randomize(options["randomize"]) if "randomize" in options
                          else cfg.randomize),
            "phase": None,
        })
        if options.get("phase") is not None:
            out["phase"] = checks.number("phase", options["phase"], lo=0.0, hi=1.0, hi_open=True)
        return out

    def reset_members(self, idx, rngs, options=None):
        """Reset members ``idx`` (int array), each drawing from its own generator (so member
        ``i`` of a vector env reproduces a scalar env with the same seed).

        Each member draws one block of uniforms from its generator — the only per-member
        Python work; everything else is vectorised.
        """
        if isinstance(options, ResetOptions):
            opt = options
        elif options is None:
            opt = self._default_options
        else:
            opt = self.parse_options(options)
        idx = np.asarray(idx, dtype=np.intp)
        if idx.size == 0:
            return
        n = self.task.n_state
        D = self.cfg.decisions_per_wingbeat
        rand = opt["randomize"]
        names = [name for name, _ in self._rand]
        width = 2 + n + 1 + 2 + len(names)
        gs = self.cfg.gust_schedule
        # a gust schedule's draws come last, so the other draws are those of an env without one
        w_sched = gs.n_uniforms if gs is not None else 0
        U = np.stack([r.random(width + w_sched) for r in rngs])  # (B, width + w_sched)
        if opt["phase"] is None:
            j = np.minimum((U[:, 0] * D).astype(np.int64), D - 1)
        else:
            j = np.full(idx.size, int(round(opt["phase"] * D)) % D)
        k = j * self.m
        direction = opt["direction"]
        if isinstance(direction, np.ndarray):
            d = np.broadcast_to(direction, (idx.size, n)).copy()
        elif direction == "random":
            d = ndtri(np.clip(U[:, 2:2 + n], 1e-300, 1.0)) * self.scale
        else:
            modes = np.flatnonzero(self.unstable_start if direction == "unstable" else self.stable_start)
            if modes.size == 0:
                raise ValueError(f"the trim cycle has no {direction} Floquet mode")
            mi = modes[np.minimum((U[:, 1] * modes.size).astype(np.int64), modes.size - 1)]
            psi = 2 * np.pi * U[:, 2]
            vec = self.P_start[k, :, mi]  # (B, n)
            d = np.real(vec * np.exp(1j * psi)[:, None])
        nrm = np.linalg.norm(d / self.scale, axis=1)
        fac = np.divide(opt["size"], nrm, out=np.zeros_like(nrm), where=nrm > 0)
        self.k[idx] = k
        self.beat[idx] = 0
        self.x[idx] = self.x_start[k] + d * fac[:, None]
        self.a_prev[idx] = 0.0
        self.t_episode[idx] = 0.0
        g = self.cfg.gust
        if g is not None:
            self.gust_start[idx] = g.start if g.start is not None else \
                g.start_range[0] + (g.start_range[1] - g.start_range[0]) * U[:, 2 + n]
        if gs is not None:
            self.sched_start[idx], self.sched_amp[idx] = gs.draw(U[:, width:])
        tb = self.cfg.turbulence
        if tb is not None:
            self.turb[idx] = ndtri(np.clip(U[:, 3 + n:5 + n], 1e-300, 1.0)) * np.asarray(tb.sigma)
        # per-episode parameters: always redrawn (nominal unless this episode randomises them)
        self.mass_scale[idx] = 1.0
        self.inertia_scale[idx] = 1.0
        self.u_offset[idx] = 0.0
        for c, (name, spec) in enumerate(self._rand):
            v = rand.get(name, 0.0)
            if not v:
                continue
            delta = v * (2.0 * U[:, 5 + n + c] - 1.0)
            if spec.target == "mass_scale":
                self.mass_scale[idx] = 1.0 + delta
            elif spec.target == "inertia_scale":
                self.inertia_scale[idx] = 1.0 + delta
            else:
                self.u_offset[idx, int(spec.target.split(":")[1])] = delta
        self.state_margin[idx] = 1.0
        self.input_margin[idx] = 1.0
        self.applied[idx] = 0.0
        if self.own_cycle is not None:
            self.own_cycle.reset(idx, self.mass_scale, self.inertia_scale, self.u_offset)
        if self.rs is not None:
            self.rs.reset(idx, self._first_measurement(idx, U))

    def _first_measurement(self, idx, U):
        """The observation members ``idx`` measure at their reset (what the delay line starts
        with): through the sensor model when ``obs_noise`` is on. Its normals come from a
        generator seeded by the member's reset draws ``U`` (one row per member), so the episode
        start is as random and as reproducible as the reset itself, equal in the scalar and the
        vector env, and the member's own stream (dynamics, later noise) is that of the same seed
        without sensor noise at the reset."""
        obs, dev = self.observe(idx)
        sd = self.realism.obs_noise
        if sd is None:
            return obs
        n = self.task.n_state
        z = np.stack([np.random.default_rng(np.ascontiguousarray(u).view(np.uint64)).standard_normal(n) for u in U])
        meas = dev + sd * z
        obs[:, :n] = np.clip(meas / self.scale, -self.obs_bound, self.obs_bound)
        return obs

    def measured(self, idx=slice(None)):
        """The observations members ``idx`` hand out now: the sensor model's last output with
        sensor realism on (noisy, delayed), else the exact :meth:`observe`."""
        if self.rs is not None and self.rs.r.sensors:
            return self.rs.obs_buf[idx, 0].copy()
        return self.observe(idx)[0]

    # -- step -----------------------------------------------------------------------------------
    def _wind(self):
        """(N, m, 2) wind at each RK4 step's midpoint of the coming decision, or None."""
        g, tb, gs = self.cfg.gust, self.cfg.turbulence, self.cfg.gust_schedule
        if g is None and tb is None and gs is None:
            return None
        w = np.zeros((self.n, self.m, 2))
        ts = self.t_episode[:, None] + (np.arange(self.m) + 0.5) * self.h
        if g is not None:
            w += g.wind(ts, self.gust_start[:, None])
        if gs is not None:
            w += gs.wind(ts, self.sched_start, self.sched_amp)
        if tb is not None:
            w += self.turb[:, None, :]
        return w * self.wind_mask

    def wind_at(self, t_episode: float, i: int = 0) -> np.ndarray:
        """The wind (forward, down) [m/s] member ``i`` feels at episode time ``t_episode``."""
        g, tb, gs = self.cfg.gust, self.cfg.turbulence, self.cfg.gust_schedule
        ts = np.array([[float(t_episode)]])
        w = np.zeros((1, 1, 2))
        if g is not None:
            w += g.wind(ts, self.gust_start[i:i + 1, None])
        if gs is not None:
            w += gs.wind(ts, self.sched_start[i:i + 1], self.sched_amp[i:i + 1])
        if tb is not None:
            w += self.turb[i]
        return (w * self.wind_mask)[0, 0]

    def wind_scale(self):
        """The largest wind speed the configuration produces [m/s] (3σ for turbulence), or None
        without wind."""
        g, tb, gs = self.cfg.gust, self.cfg.turbulence, self.cfg.gust_schedule
        ref = [abs(float(g.amplitude))] if g is not None else []
        if gs is not None:
            ref.append(float(gs.amplitude_range[1]))
        if tb is not None:
            ref.append(3.0 * float(np.max(np.asarray(tb.sigma) * self.wind_mask)))
        return max(ref) if ref else None

    def n_normals(self) -> int:
        """Standard normals each member draws per step for sensor/actuator noise."""
        return 0 if self.rs is None else self.rs.n_normals()

    def step(self, a, noise=None, z=None):
        """Advance every member by one decision with commanded actions ``a`` (N, n_a), already
        finite; ``noise`` (N, 2): turbulence normals; ``z`` (N, :meth:`n_normals`): sensor and
        actuator normals (realism options).

        Returns (obs, reward, terminated, dev, ok) — buffers owned by the core (copy to keep).
        """
        rs = self.rs
        self.input_margin = 1.0 - np.abs(a)
        a = rs.actuate(a, z) if rs is not None and rs.r.actuators else np.clip(a, -1.0, 1.0)
        self.applied = a
        u = self.u_ref + a * self.a_scale + self.u_offset
        x_new, ok = self.task.flier.advance_raw(self.t_grid[self.k], self.x, u, self.h, self.m, self._wind(),
                                                self.mass_scale, self.inertia_scale, self.num_threads)
        if self.cfg.turbulence is not None:
            self.turb = self.cfg.turbulence.advance(self.turb, self.dt, noise)
        _kernels.post_step(x_new, ok, self.x, self.k, self.beat, self.m, self.nodes, self.x_ref, self.scale,
                           self.env_bound, self.weights, a, self.effort_w, self._x_out, self._obs, self._dev,
                           self._rew, self._term, self.cost, self.effort)
        self.x, self._x_out = self._x_out, self.x
        if self.own_cycle is not None:
            self.own_cycle.update(self.x, self.k, self.cost)
        self.t_episode += self.dt
        self.a_prev = a
        self.state_margin = 1.0 - np.abs(self._dev) / self.env_bound
        obs, rew, term = self._obs, self._rew, self._term
        if rs is not None:
            if not rs.r.terminate_on_violation:  # continue through violations, at a cost
                excess = np.sum(np.maximum(0.0, -self.state_margin), axis=-1)
                hard = np.any(np.abs(self._dev) > rs.r.hard_envelope_factor * self.env_bound, axis=-1) | ~ok
                rew = np.where(hard, 0.0, np.exp(-0.5 * self.cost) - self.effort_w * self.effort
                               - rs.r.violation_cost * excess)
                term = hard
                self._rew[:], self._term[:] = rew, term
            if rs.r.sensors:
                obs = rs.sense(obs, self._dev, self.scale, self.env_bound, z)
        return obs, rew, term, self._dev, ok

    def observe(self, idx=slice(None)):
        """(obs, dev) of members ``idx`` in their current state."""
        x, k, a = self.x[idx], self.k[idx], self.a_prev[idx]
        obs = np.empty((x.shape[0], self.n_obs), np.float32)
        dev = np.empty_like(x)
        _kernels.observe(np.ascontiguousarray(x), np.ascontiguousarray(k), self.nodes, self.x_ref, self.scale,
                         self.env_bound, np.ascontiguousarray(a), obs, dev)
        return obs, dev

    def floquet_real(self, dev, k):
        """Floquet coordinates as real pairs (..., n, 2) = (Re c, Im c)."""
        c = self.floquet_coordinates(dev, k)
        return np.stack([c.real, c.imag], axis=-1)

    def info_arrays(self, dev, idx=slice(None), stepped=False):
        """Per-member info (real arrays only). ``stepped``: also the reward's components and
        ``is_success`` of the last step (members ``idx`` must then be all members)."""
        out = {
            "phase": self.k[idx] / self.nodes,
            "wingbeat": self.beat[idx].copy(),
            "deviation": dev.copy(),
            "floquet_coordinates": self.floquet_real(dev, self.k[idx]),
        }
        if stepped:
            out["constraint_margin"] = np.concatenate([self.state_margin, self.input_margin], axis=-1)
            out["constraint_violation"] = np.any(out["constraint_margin"] < 0, axis=-1)
            if self.rs is not None and self.rs.r.actuators:
                out["applied_action"] = self.applied.copy()
            out["reward_tracking"] = np.where(self._term, 0.0, np.exp(-0.5 * self.cost))
            out["reward_effort"] = np.where(self._term, 0.0, -self.effort_w * self.effort)
            out["is_success"] = ~self._term & (self.cost <= SUCCESS_RADIUS ** 2)
            if self.own_cycle is not None:
                out["is_success_own_cycle"] = ~self._term & (self.own_cycle.cost <= SUCCESS_RADIUS ** 2)
        return out
