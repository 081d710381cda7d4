"""Side-view rendering of a flier and its trim reference (pygame; headless for ``rgb_array``)."""

from __future__ import annotations

import numpy as np

__all__ = ["SideViewRenderer"]

COLORS = {
    "body": (40, 40, 40),
    "body_open": (40, 40, 40),
    "wing": (30, 90, 200),
    "feather": (90, 140, 220),
    "ghost": (190, 190, 190),
    "text": (20, 20, 20),
    "background": (250, 250, 248),
    "grid": (230, 230, 230),
}


class SideViewRenderer:
    """Draws polylines given in metres (x forward, z up) centred on a moving reference point."""

    def __init__(self, width=600, height=400, metres_across=0.3, mode="rgb_array", fps=30, title="flapenv"):
        import pygame  # imported lazily: only rendering needs it

        self.pg = pygame
        self.w, self.h = int(width), int(height)
        self.ppm = self.w / float(metres_across)
        self.grid_m = float(metres_across) / 12.0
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
        self.font = pygame.font.Font(None, 18)

    def _to_px(self, pts, centre):
        p = (np.asarray(pts, float) - centre) * self.ppm
        return [(self.w / 2 + x, self.h / 2 - z) for x, z in p]

    def frame(self, lines, ghost_lines, centre, text=""):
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
                pg.draw.lines(s, COLORS.get(kind, COLORS["wing"]), kind == "body", self._to_px(pts, centre), 3 if kind == "body" else 2)
        if text:
            for i, line in enumerate(text.split("\n")):
                s.blit(self.font.render(line, True, COLORS["text"]), (8, 8 + 16 * i))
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
