"""Side-view rendering of a flier and its trim reference (pygame; headless for ``rgb_array``).

A frame shows the flier (dark body, blue wing), its trim reference at the same phase as a
labelled grey ghost, a metric scale bar, up/forward arrows, the simulated time, wingbeat and
phase, and the current action as bars in [−1, 1].
"""

from __future__ import annotations

import os

import numpy as np

from .. import checks

__all__ = ["SideViewRenderer"]

COLORS = {
    "body": (40, 40, 40),
    "body_open": (40, 40, 40),
    "wing": (30, 90, 200),
    "feather": (90, 140, 220),
    "ghost": (185, 185, 185),
    "text": (20, 20, 20),
    "background": (250, 250, 248),
    "grid": (232, 232, 232),
    "bar": (200, 90, 40),
    "bar_bg": (225, 225, 225),
}


def _nice_length(max_m: float) -> float:
    """Largest 1-2-5 × 10^k length not above ``max_m``."""
    k = np.floor(np.log10(max_m))
    for m in (5.0, 2.0, 1.0):
        if m * 10 ** k <= max_m:
            return float(m * 10 ** k)
    return float(10 ** k)


def _label(metres: float) -> str:
    return f"{metres * 100:g} cm" if metres < 1 else f"{metres:g} m"


class SideViewRenderer:
    """Draws polylines given in metres (x forward, z up) centred on a moving reference point."""

    def __init__(self, width=600, height=400, metres_across=0.3, mode="rgb_array", fps=30, title="flapenv"):
        # no "Hello from the pygame community" banner; headless video driver when off-screen
        os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
        if mode != "human":
            os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
            os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
        import pygame  # imported lazily: only rendering needs it

        for name, v in (("width", width), ("height", height)):
            checks.integer(f"render {name}", v, lo=64, hi=4096, unit="pixels")
        self.pg = pygame
        self.w, self.h = int(width), int(height)
        self.ppm = self.w / float(metres_across)
        self.grid_m = _nice_length(float(metres_across) / 8.0)
        self.mode = mode
        self.fps = fps
        self.title = title
        self.window = None
        self.clock = None
        if mode == "human":
            pygame.display.init()  # display only: no audio device needed
            self.window = pygame.display.set_mode((self.w, self.h))
            pygame.display.set_caption(title)
            self.clock = pygame.time.Clock()
        self.surf = pygame.Surface((self.w, self.h))
        pygame.font.init()
        self.font = pygame.font.Font(None, max(14, self.h // 22))

    def _to_px(self, pts, centre):
        p = (np.asarray(pts, float) - centre) * self.ppm
        return [(self.w / 2 + x, self.h / 2 - z) for x, z in p]

    def _text(self, s, xy, color=None):
        self.surf.blit(self.font.render(s, True, color or COLORS["text"]), xy)

    def _arrow(self, start, end, label):
        pg = self.pg
        pg.draw.line(self.surf, COLORS["text"], start, end, 2)
        d = np.subtract(end, start, dtype=float)
        d /= np.linalg.norm(d)
        n = np.array([-d[1], d[0]])
        tip = np.asarray(end, float)
        pg.draw.polygon(self.surf, COLORS["text"], [tuple(tip), tuple(tip - 7 * d + 4 * n), tuple(tip - 7 * d - 4 * n)])
        self._text(label, (end[0] + 4, end[1] - 6))

    def frame(self, lines, ghost_lines, centre, title="", hud=None):
        """One frame. ``hud``: optional dict with ``time_s``, ``wingbeat``, ``phase``,
        ``actions`` (values in [−1, 1]) and ``action_names``."""
        pg = self.pg
        s = self.surf
        s.fill(COLORS["background"])
        step = self.grid_m * self.ppm
        off_x = (self.w / 2 - centre[0] * self.ppm) % step
        off_z = (self.h / 2 + centre[1] * self.ppm) % step
        for gx in np.arange(off_x, self.w, step):
            pg.draw.line(s, COLORS["grid"], (gx, 0), (gx, self.h))
        for gz in np.arange(off_z, self.h, step):
            pg.draw.line(s, COLORS["grid"], (0, gz), (self.w, gz))
        for pts, kind in ghost_lines:
            if len(pts) >= 2:
                pg.draw.lines(s, COLORS["ghost"], kind == "body", self._to_px(pts, centre), 2)
        for pts, kind in lines:
            if len(pts) >= 2:
                pg.draw.lines(s, COLORS.get(kind, COLORS["wing"]), kind == "body", self._to_px(pts, centre),
                              3 if kind == "body" else 2)
        fh = self.font.get_height()
        y = 6
        if title:
            self._text(title, (8, y))
            y += fh
        hud = hud or {}
        if "time_s" in hud:
            self._text(f"t = {hud['time_s']:.3f} s   wingbeat {hud.get('wingbeat', 0)}   "
                       f"phase {hud.get('phase', 0.0):.2f}", (8, y))
            y += fh
        # legend: grey ghost = trim reference
        pg.draw.line(s, COLORS["ghost"], (10, y + fh // 2), (34, y + fh // 2), 3)
        self._text("trim reference (same phase)", (40, y), COLORS["text"])
        # scale bar, bottom right
        L = self.grid_m * self.ppm
        x1, yb = self.w - 12, self.h - 14
        pg.draw.line(s, COLORS["text"], (x1 - L, yb), (x1, yb), 3)
        for xe in (x1 - L, x1):
            pg.draw.line(s, COLORS["text"], (xe, yb - 5), (xe, yb + 5), 2)
        self._text(_label(self.grid_m), (x1 - L, yb - fh - 2))
        # up / forward arrows, bottom left
        o = (18, self.h - 16)
        self._arrow(o, (o[0] + 36, o[1]), "forward")
        self._arrow(o, (o[0], o[1] - 36), "up")
        # action bars, right
        acts = hud.get("actions")
        if acts is not None:
            names = hud.get("action_names") or [f"a{i}" for i in range(len(acts))]
            bw, bh = 90, max(8, fh - 4)
            xb = self.w - bw - 12
            for i, (a, nm) in enumerate(zip(acts, names)):
                yy = 8 + i * (bh + 8)
                pg.draw.rect(s, COLORS["bar_bg"], (xb, yy, bw, bh))
                a = float(np.clip(a, -1, 1))
                mid = xb + bw / 2
                pg.draw.rect(s, COLORS["bar"], (min(mid, mid + a * bw / 2), yy, abs(a) * bw / 2, bh))
                pg.draw.line(s, COLORS["text"], (mid, yy - 2), (mid, yy + bh + 2), 1)
                lab = self.font.render(nm, True, COLORS["text"])
                s.blit(lab, (xb - lab.get_width() - 6, yy - 2))
        if self.mode == "human":
            self.window.blit(s, (0, 0))
            pg.event.pump()
            pg.display.flip()
            self.clock.tick(self.fps)
            return None
        return np.transpose(np.array(pg.surfarray.pixels3d(s)), (1, 0, 2)).copy()

    def close(self):
        if self.window is not None:
            self.pg.display.quit()
            self.window = None
