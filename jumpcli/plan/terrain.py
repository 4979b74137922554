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
        # Plain loops: the controllers ask this several times a tick.
        top = None
        for b in self.boxes:
            if b.contains_xy(x_m, y_m) and (top is None or b.top_z_m > top):
                top = b.top_z_m
        if top is not None:
            return top
        for g in self.gaps:
            if g.x_min_m < x_m < g.x_max_m:
                return -math.inf
        return 0.0

    def foothold_region(self, x_m: float, y_m: float) -> tuple[float, np.ndarray, np.ndarray]:
        """The flat patch holding (x, y): its height and its xy bounds (lo (2,), hi (2,)), metres.

        The planner keeps a stance foot inside this patch so that z_g is constant
        there: the terrain is piecewise flat and the NLP stays smooth. See :meth:`support_patch`.
        """
        patch = self.support_patch(x_m, y_m)
        return patch.z_m, np.array(patch.lo_m), np.array(patch.hi_m)

    def support_patch(self, x_m: float, y_m: float) -> "SupportPatch":
        """The flat patch holding (x, y), with what bounds it on each side (see :class:`SupportPatch`).

        On a box's top: the box's own sides. On the ground: unbounded in y and along x cut by
        the nearest gap on either side and by any box standing higher across this y (a hurdle,
        a platform: the patch is the ground up to its foot).

        Raises:
            ValueError: no ground at (x, y) (over a gap).
        """
        z = self.height_m(x_m, y_m)
        if not math.isfinite(z):
            raise ValueError(f"no ground at ({x_m:.3f}, {y_m:.3f})")
        lo, hi = [-math.inf, -math.inf], [math.inf, math.inf]
        lo_edges, hi_edges = ["", ""], ["", ""]

        def cut(axis: int, side: str, value: float, what: str) -> None:
            bound, edges = (lo, lo_edges) if side == "lo" else (hi, hi_edges)
            if (value > bound[axis]) if side == "lo" else (value < bound[axis]):
                bound[axis] = value
                edges[axis] = what

        owner = next((b for b in self.boxes if b.contains_xy(x_m, y_m) and b.top_z_m == z), None)
        if owner is not None:
            what = f"the edge of {owner.kind} '{owner.name}'"
            for axis in (0, 1):
                cut(axis, "lo", owner.min_m[axis], what)
                cut(axis, "hi", owner.max_m[axis], what)
        # Anything standing higher or missing ground cuts the patch along x.
        for b in self.boxes:
            if b is owner or b.top_z_m <= z or not (b.min_m[1] <= y_m <= b.max_m[1]):
                continue
            if b.max_m[0] <= x_m:
                cut(0, "lo", b.max_m[0], f"the far side of {b.kind} '{b.name}'")
            elif b.min_m[0] >= x_m:
                cut(0, "hi", b.min_m[0], f"the near side of {b.kind} '{b.name}'")
        if owner is None:
            for g in self.gaps:
                if g.x_max_m <= x_m:
                    cut(0, "lo", g.x_max_m, f"the far edge of gap '{g.name}'")
                elif g.x_min_m >= x_m:
                    cut(0, "hi", g.x_min_m, f"the near edge of gap '{g.name}'")
        return SupportPatch(z_m=z, lo_m=(lo[0], lo[1]), hi_m=(hi[0], hi[1]), lo_edges=(lo_edges[0], lo_edges[1]),
                            hi_edges=(hi_edges[0], hi_edges[1]))


@dataclass(frozen=True)
class SupportPatch:
    """A flat patch of terrain (:meth:`Terrain.support_patch`): height and xy bounds, world frame, m.

    Attributes:
        z_m: its height.
        lo_m, hi_m: (x, y) lower and upper bounds; -inf / inf where unbounded.
        lo_edges, hi_edges: (x, y) what sets each bound ("the far edge of gap 'g'", "the near
            side of hurdle 'h'", "the edge of platform 'p'"); "" where unbounded.
    """

    z_m: float
    lo_m: tuple[float, float]
    hi_m: tuple[float, float]
    lo_edges: tuple[str, str]
    hi_edges: tuple[str, str]

    @property
    def bounded(self) -> bool:
        """Some side is bounded (a patch of flat ground without obstacles is not)."""
        return any(map(math.isfinite, self.lo_m + self.hi_m))

    def as_dict(self) -> dict:
        """JSON-ready: unbounded sides as None."""
        def num(v: float) -> float | None:
            return float(v) if math.isfinite(v) else None
        return {"z_m": self.z_m, "lo_m": [num(v) for v in self.lo_m], "hi_m": [num(v) for v in self.hi_m],
                "lo_edges": list(self.lo_edges), "hi_edges": list(self.hi_edges)}
