"""Terrain: flat ground at z = 0, minus gap strips, plus boxes (platforms, hurdles).

All coordinates are in the world frame, metres, with the robot's initial COM
above the origin. A gap is a strip ``x_min_m < x < x_max_m`` across the whole
width (y), ``GAP_DEPTH_M`` deep: there is no ground in it. Boxes stand on the
ground (or span a gap) and are axis-aligned.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

GAP_DEPTH_M: float = 1.0
BOX_KINDS: tuple[str, ...] = ("platform", "hurdle")


@dataclass(frozen=True)
class TerrainBox:
    """An axis-aligned box in the world frame: ``min_m`` and ``max_m`` corners, metres."""

    name: str
    kind: str
    min_m: tuple[float, float, float]
    max_m: tuple[float, float, float]

    def __post_init__(self) -> None:
        if self.kind not in BOX_KINDS:
            raise ValueError(f"box kind must be one of {BOX_KINDS}, got {self.kind!r}")
        if any(hi <= lo for lo, hi in zip(self.min_m, self.max_m)):
            raise ValueError("box max must exceed min on every axis")

    @property
    def top_z_m(self) -> float:
        return self.max_m[2]

    def contains_xy(self, x_m: float, y_m: float) -> bool:
        return self.min_m[0] <= x_m <= self.max_m[0] and self.min_m[1] <= y_m <= self.max_m[1]


@dataclass(frozen=True)
class Gap:
    """A strip of missing ground, ``x_min_m < x < x_max_m``, across all y."""

    name: str
    x_min_m: float
    x_max_m: float

    def __post_init__(self) -> None:
        if self.x_max_m <= self.x_min_m:
            raise ValueError("gap x_max must exceed x_min")

    @property
    def width_m(self) -> float:
        return self.x_max_m - self.x_min_m


@dataclass(frozen=True)
class Terrain:
    """Ground, gaps and boxes; ``height_m(x, y)`` is the paper's z_g."""

    boxes: tuple[TerrainBox, ...] = field(default_factory=tuple)
    gaps: tuple[Gap, ...] = field(default_factory=tuple)

    def height_m(self, x_m: float, y_m: float) -> float:
        """Support height z_g at (x, y) in metres; ``-inf`` over a gap with no box."""
        tops = [b.top_z_m for b in self.boxes if b.contains_xy(x_m, y_m)]
        if tops:
            return max(tops)
        if any(g.x_min_m < x_m < g.x_max_m for g in self.gaps):
            return -math.inf
        return 0.0

    def foothold_region(self, x_m: float, y_m: float) -> tuple[float, np.ndarray, np.ndarray]:
        """The flat patch holding (x, y): its height and its xy bounds (lo (2,), hi (2,)), metres.

        The planner keeps a stance foot inside this patch so that z_g is constant
        there: the terrain is piecewise flat and the NLP stays smooth.
        """
        z = self.height_m(x_m, y_m)
        if not math.isfinite(z):
            raise ValueError(f"no ground at ({x_m:.3f}, {y_m:.3f})")
        lo = np.array([-math.inf, -math.inf])
        hi = np.array([math.inf, math.inf])
        owner = None
        for b in self.boxes:
            if b.contains_xy(x_m, y_m) and b.top_z_m == z:
                owner = b
                break
        if owner is not None:
            lo[:] = owner.min_m[:2]
            hi[:] = owner.max_m[:2]
        # Anything standing higher or missing ground cuts the patch along x.
        for b in self.boxes:
            if b is owner or b.top_z_m <= z or not (b.min_m[1] <= y_m <= b.max_m[1]):
                continue
            if b.max_m[0] <= x_m:
                lo[0] = max(lo[0], b.max_m[0])
            elif b.min_m[0] >= x_m:
                hi[0] = min(hi[0], b.min_m[0])
        if owner is None:
            for g in self.gaps:
                if g.x_max_m <= x_m:
                    lo[0] = max(lo[0], g.x_max_m)
                elif g.x_min_m >= x_m:
                    hi[0] = min(hi[0], g.x_min_m)
        return z, lo, hi
