"""Pygame drawing of the planar 3-link arm, in the style of gymnasium's classic-control envs.

The arm is seen from the side as a planar serial chain: the base sits at the image centre,
link ``k`` has absolute angle ``theta_1 + ... + theta_k`` [deg] (0 deg points right,
counter-clockwise is positive) and the link lengths are 0.4, 0.3 and 0.2 of the image's
half-size, so the fully stretched arm always fits in the frame. The reference configuration
``theta_ref`` is drawn first as a thin translucent "ghost", the actual arm on top of it with
thick dark links and joint circles, and the episode time [s] as a small label when
``pygame.font`` is available.

``render_mode="rgb_array"`` draws on an off-screen :class:`pygame.Surface` and needs no display
(it works headless); ``render_mode="human"`` opens a window and ticks a clock at ``fps``.
pygame is an optional dependency: ``pip install "astsmc-gym[render]"``.
"""

from __future__ import annotations

import itertools
import math
from typing import Any

import numpy as np
from gymnasium.error import DependencyNotInstalled

__all__ = ["ArmRenderer"]

_RENDER_MODES = ("human", "rgb_array")

# link lengths as fractions of half of the smaller image side (reach 0.9 of it)
_LINK_FRACTIONS = (0.4, 0.3, 0.2)

_BACKGROUND = (255, 255, 255)
_AXIS = (225, 225, 225)
_BASE = (90, 90, 90)
_GHOST = (110, 150, 225)
_GHOST_ALPHA = 140  # 0..255, opacity of the whole reference layer
_LINK = (40, 44, 60)
_JOINT = (200, 70, 50)
_JOINT_RIM = (25, 25, 30)
_TEXT = (30, 30, 30)


def _import_pygame() -> Any:
    """Import pygame lazily, raising :class:`DependencyNotInstalled` with the fix if missing."""
    try:
        import pygame
    except ImportError as e:
        raise DependencyNotInstalled('pygame is not installed, run `pip install "astsmc-gym[render]"`') from e
    return pygame


def _joint_angles(theta: np.ndarray | Any, name: str) -> np.ndarray:
    """Joint angles [deg] as a float array of shape ``(3,)``; non-finite entries become 0."""
    arr = np.asarray(theta, dtype=np.float64).ravel()
    if arr.shape != (len(_LINK_FRACTIONS),):
        raise ValueError(f"{name}: expected {len(_LINK_FRACTIONS)} joint angles [deg], got shape {np.shape(theta)}")
    return np.where(np.isfinite(arr), arr, 0.0)


class ArmRenderer:
    """Draws the 3-link arm and its reference configuration with pygame.

    Parameters
    ----------
    render_mode:
        ``"rgb_array"`` (off-screen; :meth:`render` returns the image) or ``"human"``
        (a window; :meth:`render` returns ``None``).
    fps:
        Frame rate [frames/s] the ``"human"`` window is throttled to.
    width, height:
        Image size [px].

    """

    def __init__(self, render_mode: str, fps: int = 50, width: int = 500, height: int = 500) -> None:
        if render_mode not in _RENDER_MODES:
            raise ValueError(f"render_mode: {render_mode!r} is not one of {list(_RENDER_MODES)}")
        for name, value in (("fps", fps), ("width", width), ("height", height)):
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value <= 0:
                raise ValueError(f"{name}: expected a positive integer, got {value!r}")
        self.render_mode = render_mode
        self.fps = int(fps)
        self.width = int(width)
        self.height = int(height)

        self._pygame = _import_pygame()
        from pygame import gfxdraw

        self._gfxdraw = gfxdraw
        self._surf: Any = None  # canvas drawn on every frame
        self._ghost: Any = None  # per-pixel-alpha layer of the reference configuration
        self._screen: Any = None  # the "human" window
        self._clock: Any = None
        self._font: Any = None
        self._font_failed = False

        half = min(self.width, self.height) / 2.0
        self._base = (self.width / 2.0, self.height / 2.0)
        self._lengths = tuple(f * half for f in _LINK_FRACTIONS)
        self._link_w = max(2.0, 0.045 * half)  # thickness of the actual links [px]
        self._ghost_w = max(1.0, 0.02 * half)  # thickness of the reference links [px]
        self._joint_r = max(3, round(0.045 * half))  # joint circle radius [px]

    # ------------------------------------------------------------------ public API
    def render(self, theta: np.ndarray, theta_ref: np.ndarray, time: float) -> np.ndarray | None:
        """Draw one frame.

        Parameters
        ----------
        theta:
            Actual joint angles [deg], shape ``(3,)``.
        theta_ref:
            Reference joint angles [deg], shape ``(3,)``, drawn as a translucent ghost.
        time:
            Episode time [s], shown as a label when a font is available.

        Returns
        -------
        numpy.ndarray or None
            ``"rgb_array"``: a new ``uint8`` array of shape ``(height, width, 3)``;
            ``"human"``: ``None`` (the frame goes to the window, throttled to ``fps``).
            Non-finite angles are drawn as 0 deg.

        """
        pg = self._pygame
        th = _joint_angles(theta, "theta")
        th_ref = _joint_angles(theta_ref, "theta_ref")
        self._ensure_open()

        surf = self._surf
        surf.fill(_BACKGROUND)
        self._draw_background(surf)

        ghost = self._ghost
        ghost.fill((0, 0, 0, 0))
        self._draw_chain(ghost, self._points(th_ref), self._ghost_w, _GHOST, joints=False)
        ghost_end = self._points(th_ref)[-1]
        self._circle(ghost, ghost_end, max(2, self._joint_r // 2), _GHOST, None)
        surf.blit(ghost, (0, 0))

        pts = self._points(th)
        self._draw_chain(surf, pts, self._link_w, _LINK, joints=True)
        self._draw_label(surf, time)

        if self.render_mode == "human":
            self._screen.blit(surf, (0, 0))
            pg.event.pump()
            self._clock.tick(self.fps)
            pg.display.flip()
            return None
        pixels = pg.surfarray.pixels3d(surf)
        try:
            return np.ascontiguousarray(np.transpose(np.array(pixels), axes=(1, 0, 2)))
        finally:
            del pixels  # release the surface lock

    def close(self) -> None:
        """Close the window and quit pygame if a ``"human"`` window was opened; idempotent."""
        if self._screen is not None:
            self._pygame.display.quit()
            self._pygame.quit()
        self._screen = None
        self._clock = None
        self._surf = None
        self._ghost = None
        self._font = None

    # ------------------------------------------------------------------ helpers
    def _ensure_open(self) -> None:
        """Create the canvas (and, in ``"human"`` mode, the window and clock) on first use."""
        pg = self._pygame
        size = (self.width, self.height)
        if self.render_mode == "human" and self._screen is None:
            pg.display.init()
            pg.display.set_caption("ThreeDofArm")
            self._screen = pg.display.set_mode(size)
            self._clock = pg.time.Clock()
        if self._surf is None:
            self._surf = pg.Surface(size)
            self._ghost = pg.Surface(size, pg.SRCALPHA)
            self._ghost.set_alpha(_GHOST_ALPHA)

    def _points(self, theta: np.ndarray) -> list[tuple[float, float]]:
        """Screen positions [px] of the base, the joints 2 and 3 and the end effector."""
        x, y = self._base
        pts = [(x, y)]
        phi = 0.0
        for angle, length in zip(theta, self._lengths, strict=True):
            phi += math.radians(float(angle) % 360.0)
            x += length * math.cos(phi)
            y -= length * math.sin(phi)  # screen y points down
            pts.append((x, y))
        return pts

    def _draw_background(self, surf: Any) -> None:
        """Faint 0 deg axis through the base and a small pedestal under it."""
        gfx = self._gfxdraw
        bx, by = (round(c) for c in self._base)
        gfx.hline(surf, 0, self.width - 1, by, _AXIS)
        r = self._joint_r
        gfx.aatrigon(surf, bx, by, bx - 2 * r, by + 3 * r, bx + 2 * r, by + 3 * r, _BASE)
        gfx.filled_trigon(surf, bx, by, bx - 2 * r, by + 3 * r, bx + 2 * r, by + 3 * r, _BASE)
        gfx.hline(surf, bx - 3 * r, bx + 3 * r, by + 3 * r, _BASE)

    def _draw_chain(
        self,
        surf: Any,
        pts: list[tuple[float, float]],
        width: float,
        color: tuple[int, int, int],
        *,
        joints: bool,
    ) -> None:
        """Links between consecutive ``pts`` as anti-aliased bars; optionally joint circles."""
        for p0, p1 in itertools.pairwise(pts):
            self._bar(surf, p0, p1, width, color)
        if joints:
            for i, p in enumerate(pts):
                fill = _BASE if i == 0 else _JOINT
                r = self._joint_r if i < len(pts) - 1 else max(2, round(0.75 * self._joint_r))
                self._circle(surf, p, r, fill, _JOINT_RIM)

    def _bar(
        self,
        surf: Any,
        p0: tuple[float, float],
        p1: tuple[float, float],
        width: float,
        color: tuple[int, int, int],
    ) -> None:
        """Anti-aliased straight bar of thickness ``width`` [px] from ``p0`` to ``p1``."""
        dx, dy = p1[0] - p0[0], p1[1] - p0[1]
        norm = math.hypot(dx, dy)
        if norm < 1e-9:
            return
        nx, ny = -dy / norm * width / 2.0, dx / norm * width / 2.0
        corners = [
            (round(p0[0] + nx), round(p0[1] + ny)),
            (round(p1[0] + nx), round(p1[1] + ny)),
            (round(p1[0] - nx), round(p1[1] - ny)),
            (round(p0[0] - nx), round(p0[1] - ny)),
        ]
        self._gfxdraw.aapolygon(surf, corners, color)
        self._gfxdraw.filled_polygon(surf, corners, color)
        # round caps so consecutive links join smoothly
        cap = max(1, round(width / 2.0))
        for p in (p0, p1):
            self._circle(surf, p, cap, color, None)

    def _circle(
        self,
        surf: Any,
        p: tuple[float, float],
        r: int,
        fill: tuple[int, int, int],
        rim: tuple[int, int, int] | None,
    ) -> None:
        """Anti-aliased filled circle of radius ``r`` [px] at ``p``, optionally with a rim."""
        gfx = self._gfxdraw
        x, y = round(p[0]), round(p[1])
        gfx.aacircle(surf, x, y, r, fill if rim is None else rim)
        gfx.filled_circle(surf, x, y, r, fill if rim is None else rim)
        if rim is not None and r > 2:
            gfx.aacircle(surf, x, y, r - 2, fill)
            gfx.filled_circle(surf, x, y, r - 2, fill)

    def _get_font(self) -> Any:
        """Return the label font, or ``None`` if ``pygame.font`` cannot be initialised."""
        pg = self._pygame
        if self._font_failed:
            return None
        try:
            if not pg.font.get_init():
                pg.font.init()
                self._font = None
            if self._font is None:
                self._font = pg.font.Font(None, max(12, round(min(self.width, self.height) / 22)))
        except Exception:  # pygame.font missing, no SDL_ttf, no default font file, ...
            self._font_failed = True
            self._font = None
        return self._font

    def _draw_label(self, surf: Any, time: float) -> None:
        """Time label ``"t = 1.234 s"`` in the top-left corner, if a font is available."""
        font = self._get_font()
        if font is None:
            return
        try:
            text = font.render(f"t = {float(time):.3f} s", True, _TEXT)
        except Exception:  # font module quit by someone else, bad time value, ...
            self._font = None
            return
        margin = max(4, round(min(self.width, self.height) / 60))
        surf.blit(text, (margin, margin))
