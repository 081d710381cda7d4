"""Side-view rendering of a flier and its trim reference (pygame; headless for ``rgb_array``).

A frame shows the flier (its parts named in a legend: body, wing, feathers / head), its trim
reference at the same phase as a grey ghost, a metric scale bar, up/forward arrows, the
simulated time, wingbeat and phase, the applied action as bars in [−1, 1] labelled with their
physical range, the wind when the env has gusts or turbulence (an arrow with its speed, the
background tinted while it blows), a red frame and the reason once the episode has
terminated, and, for fliers that declare one, a second (top) view in an inset. Text uses the
DejaVu Sans font shipped with matplotlib (pygame's default font, its fallback, sets
letters too tightly at small sizes), so frames are deterministic on one software stack.
"""

from __future__ import annotations

import importlib.util
import os
import re

import numpy as np

from .. import checks

__all__ = ["SideViewRenderer", "display_title"]

COLORS = {
    "body": (40, 40, 40),
    "body_open": (150, 70, 40),
    "wing": (30, 90, 200),
    "feather": (90, 140, 220),
    "ghost": (185, 185, 185),
    "text": (20, 20, 20),
    "background": (250, 250, 248),
    "grid": (232, 232, 232),
    "bar": (200, 90, 40),
    "bar_bg": (225, 225, 225),
    "wind": (0, 140, 140),
    "wind_band": (222, 242, 242),
    "terminated": (205, 30, 30),
    "inset": (255, 255, 255),
}


def display_title(name: str) -> str:
    """``"HawkmothHover"`` -> ``"Hawkmoth hover"`` (a task's runtime name as a title)."""
    words = re.findall(r"[A-Z][a-z0-9]*|[a-z0-9]+", name) or [name]
    return " ".join([words[0]] + [w.lower() for w in words[1:]])


def _font_path():
    """matplotlib's DejaVu Sans (a dependency of flapenv), or None (pygame's default font)."""
    spec = importlib.util.find_spec("matplotlib")
    for root in (spec.submodule_search_locations or []) if spec is not None else []:
        path = os.path.join(root, "mpl-data", "fonts", "ttf", "DejaVuSans.ttf")
        if os.path.isfile(path):
            return path
    return None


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
        path = _font_path()
        size = max(10, self.h // 32) if path else max(14, self.h // 22)
        self.font = pygame.font.Font(path, size)
        self.small = pygame.font.Font(path, max(9, size - 2))

    def _to_px(self, pts, centre):
        p = (np.asarray(pts, float) - centre) * self.ppm
        return [(self.w / 2 + x, self.h / 2 - z) for x, z in p]

    def _text(self, s, xy, color=None, font=None):
        img = (font or self.font).render(s, True, color or COLORS["text"])
        self.surf.blit(img, xy)
        return img.get_width()

    def _arrow(self, start, end, label):
        pg = self.pg
        pg.draw.line(self.surf, COLORS["text"], start, end, 2)
        d = np.subtract(end, start, dtype=float)
        d /= np.linalg.norm(d)
        n = np.array([-d[1], d[0]])
        tip = np.asarray(end, float)
        pg.draw.polygon(self.surf, COLORS["text"], [tuple(tip), tuple(tip - 7 * d + 4 * n), tuple(tip - 7 * d - 4 * n)])
        self._text(label, (end[0] + 4, end[1] - 6))

    def frame(self, lines, ghost_lines, centre, title="", hud=None, inset=None):
        """One frame.

        Parameters
        ----------
        lines, ghost_lines : list of (points (k, 2) [m], kind)
            The flier and its trim reference (x forward, z up).
        centre : (2,) point of the view's centre [m].
        title : str
        hud : dict, optional
            ``time_s``, ``wingbeat``, ``phase``; ``actions`` (applied, in [−1, 1]) with
            ``action_labels`` (what ±1 means physically); ``legend`` (pairs kind, label);
            ``wind`` ((forward, down) [m/s]) with ``wind_ref`` (the speed drawn 60 px long);
            ``terminated`` (the reason, or None).
        inset : dict, optional
            A second view: ``lines`` (points (k, 2) [m], kind) in the inset's own axes,
            ``metres_across`` and ``title``.
        """
        pg = self.pg
        s = self.surf
        hud = hud or {}
        s.fill(COLORS["background"])
        wind = hud.get("wind")
        if wind is not None:  # the background tinted with the wind's strength
            ref = float(hud.get("wind_ref") or 1.0)
            k = min(1.0, float(np.hypot(*wind)) / ref)
            band = tuple(int(b + (c - b) * k) for b, c in zip(COLORS["background"], COLORS["wind_band"]))
            pg.draw.rect(s, band, (0, 0, self.w, self.h))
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
        if "time_s" in hud:
            self._text(f"t = {hud['time_s']:.3f} s   wingbeat {hud.get('wingbeat', 0)}   "
                       f"phase {hud.get('phase', 0.0):.2f}", (8, y), font=self.small)
            y += fh + 2
        # legend: the flier's parts, then the ghost
        sh = self.small.get_height()
        for kind, label in list(hud.get("legend", ())) + [("ghost", "trim reference (same phase)")]:
            yy = y + sh // 2
            pg.draw.line(s, COLORS.get(kind, COLORS["wing"]), (10, yy), (30, yy), 3 if kind == "body" else 2)
            self._text(label, (36, y), font=self.small)
            y += sh
        if wind is not None:
            self._wind_arrow(wind, float(hud.get("wind_ref") or 1.0), (8, y + 4))
        # scale bar, bottom right
        L = self.grid_m * self.ppm
        x1, yb = self.w - 12, self.h - 14
        pg.draw.line(s, COLORS["text"], (x1 - L, yb), (x1, yb), 3)
        for xe in (x1 - L, x1):
            pg.draw.line(s, COLORS["text"], (xe, yb - 5), (xe, yb + 5), 2)
        self._text(_label(self.grid_m), (x1 - L, yb - fh - 2), font=self.small)
        # up / forward arrows, bottom left
        o = (18, self.h - 16)
        self._arrow(o, (o[0] + 36, o[1]), "forward")
        self._arrow(o, (o[0], o[1] - 36), "up")
        acts = hud.get("actions")
        if acts is not None:
            self._action_bars(acts, hud.get("action_labels") or [f"a{i}" for i in range(len(acts))])
        if inset is not None:
            self._inset(inset)
        why = hud.get("terminated")
        if why:
            pg.draw.rect(s, COLORS["terminated"], (0, 0, self.w, self.h), 4)
            img = self.font.render(f"TERMINATED: {why}", True, (255, 255, 255))
            bw = img.get_width() + 16
            x0 = (self.w - bw) // 2
            pg.draw.rect(s, COLORS["terminated"], (x0, self.h - fh - 14, bw, fh + 8))
            s.blit(img, (x0 + 8, self.h - fh - 10))
        if self.mode == "human":
            self.window.blit(s, (0, 0))
            pg.event.pump()
            pg.display.flip()
            self.clock.tick(self.fps)
            return None
        return np.transpose(np.array(pg.surfarray.pixels3d(s)), (1, 0, 2)).copy()

    def _action_bars(self, acts, labels):
        """One bar per applied action in [−1, 1], top right, its physical meaning above it."""
        pg, s = self.pg, self.surf
        bw, bh = 110, max(6, self.small.get_height() // 2)
        sh = self.small.get_height()
        xr = self.w - 10
        y = 6
        for a, lab in zip(acts, labels):
            img = self.small.render(lab, True, COLORS["text"])
            s.blit(img, (xr - img.get_width(), y))
            y += sh
            xb = xr - bw
            pg.draw.rect(s, COLORS["bar_bg"], (xb, y, bw, bh))
            pg.draw.rect(s, COLORS["ghost"], (xb, y, bw, bh), 1)
            a = float(np.clip(a, -1, 1))
            mid = xb + bw / 2
            pg.draw.rect(s, COLORS["bar"], (min(mid, mid + a * bw / 2), y, abs(a) * bw / 2, bh))
            pg.draw.line(s, COLORS["text"], (mid, y - 2), (mid, y + bh + 2), 1)
            for xe, t in ((xb, "−1"), (xr, "+1")):
                img = self.small.render(t, True, COLORS["ghost"])
                s.blit(img, (xb - img.get_width() - 3 if t == "−1" else xr - img.get_width(), y + bh))
            y += bh + sh + 2

    def _wind_arrow(self, wind, ref, xy):
        """The wind (forward, down) [m/s] as an arrow (``ref`` m/s = 60 px) and its speed."""
        pg = self.pg
        speed = float(np.hypot(*wind))
        x0, y0 = xy
        if speed == 0:
            direction = ""
        elif abs(wind[1]) >= abs(wind[0]):
            direction = " down" if wind[1] > 0 else " up"
        else:
            direction = " forward" if wind[0] > 0 else " backward"
        self._text(f"wind {speed:.2f} m/s{direction}", (x0 + 70, y0 + 24), COLORS["wind"], font=self.small)
        c = np.array([x0 + 34, y0 + 30], float)
        if speed > 0:
            d = np.array([wind[0], wind[1]], float) / speed  # screen y points down, as W_z
            L = 60 * min(speed / ref, 1.0)
            a, b = c - 0.5 * L * d, c + 0.5 * L * d
            pg.draw.line(self.surf, COLORS["wind"], a, b, 3)
            n = np.array([-d[1], d[0]])
            pg.draw.polygon(self.surf, COLORS["wind"], [tuple(b + 2 * d), tuple(b - 8 * d + 5 * n), tuple(b - 8 * d - 5 * n)])
        else:
            pg.draw.circle(self.surf, COLORS["wind"], c, 3, 1)

    def _inset(self, inset):
        """A second view in a box at the bottom, right of centre (its own scale, centred on 0)."""
        pg, s = self.pg, self.surf
        bw, bh = int(self.w * 0.3), int(self.h * 0.3)
        x0, y0 = self.w - bw - 10, self.h - bh - 40
        pg.draw.rect(s, COLORS["inset"], (x0, y0, bw, bh))
        pg.draw.rect(s, COLORS["ghost"], (x0, y0, bw, bh), 1)
        ppm = bw / float(inset["metres_across"])
        cx, cy = x0 + bw / 2, y0 + bh / 2 + self.small.get_height() / 2
        for pts, kind in inset["lines"]:
            p = np.asarray(pts, float)
            if len(p) >= 2:
                px = [(cx + u * ppm, cy - v * ppm) for u, v in p]
                closed = kind in ("body", "wing_area")
                pg.draw.lines(s, COLORS.get(kind, COLORS["wing"]) if kind != "wing_area" else COLORS["feather"],
                              closed, px, 2)
        self._text(inset.get("title", ""), (x0 + 4, y0 + 2), font=self.small)

    def close(self):
        if self.window is not None:
            self.pg.display.quit()
            self.window = None
